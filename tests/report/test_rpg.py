"""rpg results folders read as they are: layouts, trials, eval_cfg.yaml (docs/methods.md §21)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.cli import cli
from mavtool.errors import BadInput
from mavtool.io.trajfile import write_trajectory
from mavtool.report.eval_vio import run_vio_eval
from mavtool.report.rpg import dataset_of, tasks_from_rpg, trials_in_run_folder
from mavtool.trajectory import Trajectory
from tests.metrics.test_metrics import wavy
from tests.report.test_eval_vio import as_config_keys


def run_folder(path: Path, files: list[str], cfg: str | None = "align_type: posyaw\nalign_num_frames: -1\n",
               gt: bool = True) -> Path:
    path.mkdir(parents=True)
    truth = wavy(n=300, rate=20.0)
    if gt:
        write_trajectory(path / "stamped_groundtruth.txt", truth, "tum")
    for k, name in enumerate(files):
        est = Trajectory(truth.t, truth.p_W + 0.01 * (k + 1) * np.sin(truth.t)[:, None], truth.q_W_X, "e")
        write_trajectory(path / name, est, "tum")
    if cfg is not None:
        (path / "eval_cfg.yaml").write_text(cfg)
    return path


def test_trials_numbered_unnumbered_and_kinds(tmp_path: Path) -> None:
    f = run_folder(tmp_path / "r", ["stamped_traj_estimate10.txt", "stamped_traj_estimate2.txt", "stamped_traj_estimate.txt",
                                    "stamped_ba_estimate0.txt", "stamped_traj_estimate_x.txt"])
    assert [(n, p.name) for n, p in trials_in_run_folder(f)] == [
        (None, "stamped_traj_estimate.txt"), (2, "stamped_traj_estimate2.txt"), (10, "stamped_traj_estimate10.txt")]
    g = run_folder(tmp_path / "s", ["stamped_ba_estimate1.txt", "stamped_ba_estimate0.txt"])
    assert [n for n, _ in trials_in_run_folder(g)] == [0, 1]
    assert trials_in_run_folder(run_folder(tmp_path / "t", [])) == []


def test_dataset_from_the_run_folder_name() -> None:
    assert dataset_of("laptop_vislam_rp_V1_02", "vislam_rp") == "V1_02"
    assert dataset_of("laptop_vislam_rp_V1_02", "vislam_rp", "laptop") == "V1_02"
    assert dataset_of("tx2_vio_mono_MH_01", "vio_mono", "tx2") == "MH_01"
    assert dataset_of("vio_MH_01", "vio") == "MH_01"
    assert dataset_of("odd", "vio") == "odd"


def test_both_layouts_give_the_same_tasks(tmp_path: Path) -> None:
    for base in (tmp_path / "flat", tmp_path / "deep" / "laptop"):
        for alg in ("alg_a", "alg_b"):
            for ds in ("MH_04", "V1_02"):
                run_folder(base / alg / f"laptop_{alg}_{ds}", ["stamped_traj_estimate0.txt", "stamped_traj_estimate1.txt"])
    flat, deep = tasks_from_rpg(tmp_path / "flat"), tasks_from_rpg(tmp_path / "deep")
    key = [(t.estimator, t.dataset, t.trial) for t in flat]
    assert key == [(a, d, n) for a in ("alg_a", "alg_b") for d in ("MH_04", "V1_02") for n in (0, 1)]
    assert [(t.estimator, t.dataset, t.trial) for t in deep] == key
    t = deep[0]
    assert t.evaluation == "vio-eval" and [r for r, _ in t.inputs] == ["gt", "estimate"]
    assert t.params_dict()["source"] == "laptop/alg_a/laptop_alg_a_MH_04/stamped_traj_estimate0.txt"
    assert flat[0].params_dict()["source"] == "alg_a/laptop_alg_a_MH_04/stamped_traj_estimate0.txt"


def test_two_platforms_keep_their_estimators_apart(tmp_path: Path) -> None:
    for plat in ("laptop", "tx2"):
        run_folder(tmp_path / plat / "vio" / f"{plat}_vio_MH_01", ["stamped_traj_estimate.txt"])
    assert [(t.estimator, t.dataset, t.trial) for t in tasks_from_rpg(tmp_path)] == [
        ("laptop/vio", "MH_01", None), ("tx2/vio", "MH_01", None)]


@pytest.mark.parametrize(("cfg", "align", "n_align"), [
    ("align_type: posyaw\nalign_num_frames: -1\n", "posyaw", "all"),
    ("align_type: sim3\nalign_num_frames: 50\n", "sim3", 50),
    ("align_type: se3\nalign_num_frames: 3\n", "se3", 3),
    ("align_type: none\nalign_num_frames: -1\n", "none", "all"),
    (None, "sim3", "all"),  # rpg's defaults without eval_cfg.yaml
])
def test_eval_cfg_is_honoured(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, cfg: str | None, align: str,
                              n_align: int | str) -> None:
    run_folder(tmp_path / "alg" / "pc_alg_V1_01", ["stamped_traj_estimate0.txt"], cfg)
    (task,) = tasks_from_rpg(tmp_path)
    out = run_vio_eval(task)
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(cli, ["vio-eval", "alg/pc_alg_V1_01/stamped_groundtruth.txt", "alg/pc_alg_V1_01/stamped_traj_estimate0.txt",
                                   "--align", align, "--n-align", str(n_align), "--json", "e.json"])
    assert res.exit_code == 0, res.output
    assert out.result == as_config_keys(json.loads((tmp_path / "e.json").read_text())["estimates"][0])
    assert out.protocol["align"] == align and out.protocol["n_align"] == n_align
    assert out.result["alignment"]["method"] == align
    assert out.result["alignment"]["n"] == out.protocol["aligned_frames"] == (0 if align == "none" else 300 if n_align == "all" else n_align)


def test_params_override_the_eval_cfg(tmp_path: Path) -> None:
    run_folder(tmp_path / "alg" / "pc_alg_V1_01", ["stamped_traj_estimate0.txt"])
    (task,) = tasks_from_rpg(tmp_path, {"align": "se3", "max_diff": 0.02})
    out = run_vio_eval(task)
    assert (out.protocol["align"], out.protocol["max_diff_s"]) == ("se3", 0.02)
    assert out.protocol["rpg_eval_cfg"] == {"align_type": "posyaw", "align_num_frames": -1}


@pytest.mark.parametrize("cfg", ["align_type: umeyama\n", "align_type: sim3\nalign_num_frames: 0\n", "- a\n- b\n"])
def test_bad_eval_cfg_names_the_file(tmp_path: Path, cfg: str) -> None:
    run_folder(tmp_path / "alg" / "pc_alg_V1_01", ["stamped_traj_estimate0.txt"], cfg)
    with pytest.raises(BadInput, match=r"eval_cfg\.yaml"):
        tasks_from_rpg(tmp_path)


def test_run_folder_without_ground_truth_fails_naming_the_folder(tmp_path: Path) -> None:
    run_folder(tmp_path / "alg" / "pc_alg_MH_01", ["stamped_traj_estimate.txt"], gt=False)
    run_folder(tmp_path / "alg" / "pc_alg_MH_02", ["stamped_traj_estimate.txt"])
    a, b = tasks_from_rpg(tmp_path)
    with pytest.raises(BadInput) as exc:
        run_vio_eval(a)
    msg = str(exc.value)
    assert msg.startswith("alg/pc_alg_MH_01: ") and "stamped_groundtruth.txt" in msg and "\n" not in msg
    assert run_vio_eval(b).result["ate"]["trans"]["rmse"] > 0


def test_not_an_rpg_folder(tmp_path: Path) -> None:
    (tmp_path / "x" / "y").mkdir(parents=True)
    with pytest.raises(BadInput, match="no rpg run folder"):
        tasks_from_rpg(tmp_path)
    with pytest.raises(BadInput, match="no such folder"):
        tasks_from_rpg(tmp_path / "absent")


def test_estimate_only_sets_in_shared(shared_data: Path) -> None:
    tasks = tasks_from_rpg(shared_data / "trajectories/rpg/results/euroc_mono_stereo")
    assert len(tasks) == 12 and {t.estimator for t in tasks} == {"vio_mono", "vio_stereo"}
    with pytest.raises(BadInput, match=r"^laptop/vio_mono/laptop_vio_mono_MH_01: .*without stamped_groundtruth"):
        run_vio_eval(tasks[0])
