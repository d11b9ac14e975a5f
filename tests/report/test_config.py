"""The report config: its errors name the file and the key; glob, LOG:TOPIC and rpg trials."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mavtool.errors import BadInput, ParamError
from mavtool.report.config import load_config
from mavtool.report.eval_vio import eval_params


def write(tmp: Path, text: str) -> Path:
    p = tmp / "report.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(("text", "key"), [
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {vio-eval: {estimators: {A: a.txt}}}\nextra: 1\n", "extra"),
    ("datasets: {V1.02: {gt: g.txt}}\nevaluations: {vio-eval: {estimators: {A: a.txt}}}\n", "datasets"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {vio-evl: {estimators: {A: a.txt}}}\n", "evaluations.vio-evl"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {vio-eval: {params: {align: sim4}, estimators: {A: a.txt}}}\n",
     "evaluations.vio-eval.params.align"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {vio-eval: {datasets: [V2], estimators: {A: a.txt}}}\n",
     "evaluations.vio-eval.datasets"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {allan: {params: {taus_per_decade: 0}}}\n", "evaluations.allan"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {detect: {depth: /d}}\n", "evaluations.detect.depth"),
    ("datasets: {V1: {gt: g.txt}}\nevaluations: {vio-eval: {estimators: {A: a.txt}}}\ngates: 3\n", "gates"),
])
def test_errors_name_the_file_and_the_key(tmp_path: Path, text: str, key: str) -> None:
    cfg = write(tmp_path, text)
    with pytest.raises(ParamError) as exc:
        load_config(cfg)
    msg = str(exc.value)
    assert msg.startswith(f"{cfg}: {key}") and "\n" not in msg


def test_glob_trials_by_the_integer_in_the_name_or_the_sorted_index(tmp_path: Path) -> None:
    (tmp_path / "gt").mkdir()
    (tmp_path / "gt" / "V1_02.txt").write_text("0 0 0 0 0 0 0 1\n")
    runs = tmp_path / "runs"
    runs.mkdir()
    for n in (10, 2, 7):
        (runs / f"est_{n}_V1_02.txt").write_text("x")  # two integers: the last one is the trial
    for s in ("b", "a", "c"):
        (runs / f"other_{s}.txt").write_text("x")
    cfg = write(tmp_path, """
datasets: {V1_02: {gt: gt/V1_02.txt, log: logs/V1_02.bag}}
evaluations:
  vio-eval:
    params: {align: posyaw, n_align: all}
    estimators:
      S-MSCKF: "runs/est_*_{dataset}.txt"
      other: {estimate: "runs/other_*.txt"}
      onboard: "{log}:/vio/odometry"
gates: ["vio-eval.S-MSCKF.V1_02.ate.trans.rmse > 0.3"]
""")
    cfg_doc = load_config(cfg)
    by = {(t.estimator, t.trial): t for t in cfg_doc.tasks}
    assert sorted(k for k in by if k[0] == "S-MSCKF") == [("S-MSCKF", 2), ("S-MSCKF", 7), ("S-MSCKF", 10)]
    assert Path(by["S-MSCKF", 7].inputs_dict()["estimate"]).name == "est_7_V1_02.txt"
    assert Path(by["other", 0].inputs_dict()["estimate"]).name == "other_a.txt"  # no integer: sorted index
    assert Path(by["other", 2].inputs_dict()["estimate"]).name == "other_c.txt"
    onboard = by["onboard", None].inputs_dict()["estimate"]
    assert onboard == f"{tmp_path / 'logs' / 'V1_02.bag'}:/vio/odometry"
    resolved, _ = eval_params(by["S-MSCKF", 2].params_dict())
    assert (resolved.align, resolved.n_align, resolved.rpe_delta) == ("posyaw", None, 0.5)
    assert by["S-MSCKF", 7].params_dict()["source"] == "runs/est_7_V1_02.txt"  # as the config names it
    assert by["onboard", None].params_dict()["source"] == "logs/V1_02.bag:/vio/odometry"
    assert cfg_doc.gates == ("vio-eval.S-MSCKF.V1_02.ate.trans.rmse > 0.3",)


def test_a_glob_matching_nothing_is_bad_input(tmp_path: Path) -> None:
    cfg = write(tmp_path, "datasets: {V1: {gt: g.txt}}\nevaluations: {vio-eval: {estimators: {A: 'runs/*.txt'}}}\n")
    with pytest.raises(BadInput, match=r"evaluations.vio-eval.estimators.A: 'runs/\*.txt' matches no file"):
        load_config(cfg)


def test_rpg_run_folder_gives_trials_ground_truth_and_eval_cfg(tmp_path: Path) -> None:
    run = tmp_path / "laptop" / "rovio" / "laptop_rovio_MH_01"
    run.mkdir(parents=True)
    (run / "stamped_groundtruth.txt").write_text("x")
    (run / "eval_cfg.yaml").write_text("align_type: posyaw\nalign_num_frames: -1\n")
    for n in (0, 1, 2):
        (run / f"stamped_traj_estimate{n}.txt").write_text("x")
    cfg = write(tmp_path, """
datasets: {MH_01: {log: MH_01.bag}}
evaluations:
  vio-eval:
    params: {rpe_delta: 2, rpe_unit: m}
    estimators: {rovio: {rpg: "laptop/rovio/laptop_rovio_{dataset}"}}
""")
    tasks = load_config(cfg).tasks
    assert [t.trial for t in tasks] == [0, 1, 2]
    assert all(Path(t.inputs_dict()["gt"]) == run / "stamped_groundtruth.txt" for t in tasks)
    p = tasks[0].params_dict()
    assert (p["align"], p["n_align"], p["rpe_delta"], p["rpe_unit"]) == ("posyaw", None, 2.0, "m")


def test_library_evaluations_one_task_per_dataset_with_a_log(tmp_path: Path) -> None:
    (tmp_path / "sizes.yaml").write_text("a: [1, 1, 2]\n")
    cfg = write(tmp_path, """
datasets: {still: imu.csv, V1: {gt: g.txt}, F1: {log: f1.mcap}}
evaluations:
  allan: {datasets: [still], gyro_topic: /imu/gyro, params: {taus_per_decade: 8}}
  detect: {datasets: [F1], set: "detect.t_h=0.4", obstacle_sizes: sizes.yaml}
""")
    tasks = load_config(cfg).tasks
    allan, det = tasks
    assert (allan.evaluation, allan.dataset, allan.estimator, allan.trial) == ("allan", "still", None, None)
    assert allan.params_dict() == {"gyro_topic": "/imu/gyro", "taus_per_decade": 8}
    assert det.params_dict() == {"set": ("detect.t_h=0.4",)}
    assert [r for r, _ in det.inputs] == ["log", "obstacle_sizes"]


def _rpg_folder(root: Path, seeds: tuple[int, ...] = (0, 1)) -> Path:
    """An rpg run folder without eval_cfg.yaml (rpg's defaults: sim3 over all frames) whose estimates
    carry a scale error, so that se3 or a window of 100 frames gives other numbers."""
    from mavtool.io.trajfile import write_trajectory
    from mavtool.trajectory import Trajectory
    from tests.metrics.test_metrics import wavy

    run = root / "laptop" / "vis" / "laptop_vis_MH_01"
    run.mkdir(parents=True)
    gt = wavy(n=400, rate=20.0)
    write_trajectory(run / "stamped_groundtruth.txt", gt, "tum")
    for n in seeds:
        rng = np.random.default_rng(n)
        drift = np.linspace(0, 1, len(gt))[:, None] * [0.3, -0.2, 0.1]
        est = Trajectory(gt.t, 1.1 * gt.p_W + drift + 0.01 * rng.standard_normal(gt.p_W.shape), gt.q_W_X, "est")
        write_trajectory(run / f"stamped_traj_estimate{n}.txt", est, "tum")
    return run


def _report(*args: str) -> dict:
    from click.testing import CliRunner

    from mavtool.cli import cli

    res = CliRunner().invoke(cli, ["report", *args, "--no-cache", "--workers", "1"])
    assert res.exit_code == 0, res.output
    return json.loads((Path(args[args.index("--out") + 1]) / "summary.json").read_text())


def _strings(doc: object) -> list[str]:
    if isinstance(doc, dict):
        return [s for k, v in doc.items() for s in (str(k), *_strings(v))]
    if isinstance(doc, list):
        return [s for v in doc for s in _strings(v)]
    return [doc] if isinstance(doc, str) else []


def test_a_config_listed_rpg_folder_gives_what_rpg_gives_and_no_absolute_path(tmp_path: Path) -> None:
    _rpg_folder(tmp_path / "rpg")
    cfg = write(tmp_path, """
datasets: {MH_01: {gt: rpg/laptop/vis/laptop_vis_MH_01/stamped_groundtruth.txt}}
evaluations:
  vio-eval:
    estimators:
      vis: {rpg: "rpg/laptop/vis/laptop_vis_{dataset}"}
      glob: "rpg/laptop/vis/laptop_vis_{dataset}/stamped_traj_estimate*.txt"
""")
    assert cfg.is_absolute()
    by_config = _report(str(cfg), "--out", str(tmp_path / "a"))
    by_rpg = _report("--rpg", str(tmp_path / "rpg" / "laptop"), "--out", str(tmp_path / "b"))
    config_rows = {t["trial"]: t for t in by_config["tasks"] if t["estimator"] == "vis"}
    rpg_rows = {t["trial"]: t for t in by_rpg["tasks"]}
    assert sorted(config_rows) == sorted(rpg_rows) == [0, 1]
    for n, row in rpg_rows.items():
        got = config_rows[n]
        assert got["status"] == row["status"] == "ok"
        assert got["result"]["source"] == f"rpg/laptop/vis/laptop_vis_MH_01/stamped_traj_estimate{n}.txt"
        assert {**got["result"], "source": None} == {**row["result"], "source": None}
        assert got["protocol"] == row["protocol"]
        assert got["protocol"]["rpg_eval_cfg"] == {"align_type": "sim3", "align_num_frames": -1}
        assert (got["protocol"]["align"], got["protocol"]["n_align"]) == ("sim3", "all")
    globbed = {t["trial"]: t["result"]["source"] for t in by_config["tasks"] if t["estimator"] == "glob"}
    assert globbed == {n: f"rpg/laptop/vis/laptop_vis_MH_01/stamped_traj_estimate{n}.txt" for n in (0, 1)}
    text = (tmp_path / "a" / "summary.json").read_text()
    assert str(tmp_path) not in text
    assert not [s for s in _strings(by_config) if Path(s).is_absolute() or s.startswith("/")]


def test_a_config_task_on_kitti_without_times_resolves_as_the_command(tmp_path: Path) -> None:
    """No params in the config: RPE by frames, as ``mavtool vio-eval`` with no options does."""
    from mavtool.io.trajfile import write_trajectory
    from mavtool.report.eval_vio import run_vio_eval
    from mavtool.trajectory import Trajectory
    from tests.metrics.test_metrics import wavy
    from tests.report.test_eval_vio import as_config_keys, cli_estimate

    gt = wavy(n=200, rate=20.0)
    rng = np.random.default_rng(5)
    write_trajectory(tmp_path / "gt.txt", gt, "kitti")
    write_trajectory(tmp_path / "est.txt", Trajectory(gt.t, gt.p_W + 0.02 * rng.standard_normal(gt.p_W.shape),
                                                      gt.q_W_X, "est"), "kitti")
    cfg = write(tmp_path, "datasets: {K: {gt: gt.txt}}\nevaluations: {vio-eval: {estimators: {E: est.txt}}}\n")
    (task,) = load_config(cfg).tasks
    got = run_vio_eval(task).result
    want = as_config_keys(cli_estimate(str(tmp_path / "gt.txt"), str(tmp_path / "est.txt"), [], tmp_path / "o.json"))
    assert got["rpe"]["unit"] == "f" and got == {**want, "source": "est.txt"}
