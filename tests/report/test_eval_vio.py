"""The vio-eval task equals a separate ``mavtool vio-eval --json`` run (docs/methods.md §21)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.cli import cli
from mavtool.errors import BadInput
from mavtool.io.trajfile import write_trajectory
from mavtool.report.eval_vio import run_vio_eval
from mavtool.report.model import Task, make_params
from mavtool.report.rpg import tasks_from_rpg
from mavtool.trajectory import Trajectory
from tests.metrics.test_metrics import wavy

RPG_SET = "trajectories/rpg/results/euroc_vislam_mono"
#: the fixed sample of trials checked per run folder in the test (all 40: methods note, bench command)
SAMPLE_TRIALS = (0, 9)


def cli_estimate(gt: str, est: str, args: list[str], out: Path) -> dict:
    """``estimates[0]`` of a separate ``mavtool vio-eval GT EST --json`` run."""
    res = CliRunner().invoke(cli, ["vio-eval", gt, est, *args, "--json", str(out)])
    assert res.exit_code == 0, res.output
    return json.loads(out.read_text())["estimates"][0]


def as_config_keys(doc: dict) -> dict:
    """The command's JSON with the remedies in its warnings spelt as the report's config keys
    (``--n-align`` -> ``n_align``), the one way the task's result differs from it."""
    warnings = [re.sub(r"--([a-z][a-z-]*)", lambda m: m.group(1).replace("-", "_"), w) for w in doc["warnings"]]
    return {**doc, "warnings": warnings}


def test_rpg_trials_equal_separate_vio_eval_runs(shared_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Must-show: rpg's eval_cfg (posyaw, all frames) gives `vio-eval --align posyaw --n-align all`."""
    root = shared_data / RPG_SET
    tasks = tasks_from_rpg(root)
    assert len(tasks) == 40
    assert {(t.estimator, t.dataset) for t in tasks} == {(a, d) for a in ("vislam_ba", "vislam_rp") for d in ("MH_04", "V1_02")}
    monkeypatch.chdir(root)  # the result names the estimate by its path relative to the rpg folder, as given to the CLI
    checked = 0
    for task in tasks:
        if task.trial not in SAMPLE_TRIALS:
            continue
        got = run_vio_eval(task)
        rel = task.params_dict()["source"]
        gt_rel = str(Path(rel).parent / "stamped_groundtruth.txt")
        want = as_config_keys(cli_estimate(gt_rel, rel, ["--align", "posyaw", "--n-align", "all"], tmp_path / "e.json"))
        assert abs(got.result["ate"]["trans"]["rmse"] - want["ate"]["trans"]["rmse"]) <= 1e-12
        assert got.result == want
        assert got.protocol["align"] == "posyaw" and got.protocol["n_align"] == "all"
        assert got.protocol["aligned_frames"] == want["matched"]
        assert got.protocol["rpg_eval_cfg"] == {"align_type": "posyaw", "align_num_frames": -1}
        checked += 1
    assert checked == 8


#: ate.trans.rmse over the 10 trials of each run folder, from 40 separate `mavtool vio-eval --align posyaw
#: --n-align all --json` subprocess runs (numpy: mean, sample std ddof=1, median, min, max; methods note)
CLI_AGGREGATES = {
    ("vislam_ba", "MH_04"): (0.18845035513275413, 0.08145615482471759, 0.15152528016321992, 0.10561437158120499, 0.33973847688844333),
    ("vislam_ba", "V1_02"): (0.029637809440476382, 0.013247528244104462, 0.023070318533928935, 0.01980686459373431, 0.06223535088198169),
    ("vislam_rp", "MH_04"): (0.20185103589149528, 0.03082528426023193, 0.2033566252730957, 0.13612950250708677, 0.24355102810005877),
    ("vislam_rp", "V1_02"): (0.06785578368583053, 0.006204349331459095, 0.06544438811782391, 0.05995664234465321, 0.07899678245165571),
}


def test_rpg_aggregate_is_numpy_over_the_trials(shared_data: Path) -> None:
    """The report's aggregate over the 10 task results of one run folder equals numpy on them and the
    numbers of the separate CLI runs."""
    from mavtool.report.aggregate import aggregate
    from mavtool.report.runner import TaskRecord

    key = ("vislam_ba", "V1_02")
    tasks = [t for t in tasks_from_rpg(shared_data / RPG_SET) if (t.estimator, t.dataset) == key]
    assert [t.trial for t in tasks] == list(range(10))
    outcomes = [run_vio_eval(t) for t in tasks]
    x = np.array([o.result["ate"]["trans"]["rmse"] for o in outcomes])
    numpy_stats = (np.mean(x), np.std(x, ddof=1), np.median(x), np.min(x), np.max(x))
    np.testing.assert_allclose(numpy_stats, CLI_AGGREGATES[key], rtol=0, atol=1e-12)
    rows = aggregate([TaskRecord(t, "ok", None, False, o, ()) for t, o in zip(tasks, outcomes, strict=True)])
    (row,) = [r for r in rows if r["metric"] == "ate.trans.rmse"]
    assert (row["evaluation"], row["estimator"], row["dataset"], row["n"]) == ("vio-eval", *key, 10)
    np.testing.assert_allclose([row[s] for s in ("mean", "std", "median", "min", "max")], numpy_stats, rtol=0, atol=1e-12)


@pytest.fixture
def pair(tmp_path: Path) -> tuple[Path, Path]:
    gt = wavy(n=500, rate=40.0)
    rng = np.random.default_rng(3)
    keep = np.sort(rng.choice(len(gt), 300, replace=False))
    est = Trajectory(gt.t[keep] + 0.004, 1.02 * gt.p_W[keep] + 0.01 * rng.standard_normal((300, 3)) + [1.0, 0.0, 0.2],
                     gt.q_W_X[keep], "est")
    write_trajectory(tmp_path / "gt.txt", gt, "tum")
    write_trajectory(tmp_path / "est.csv", est, "euroc")
    return tmp_path / "gt.txt", tmp_path / "est.csv"


@pytest.mark.parametrize(("options", "args"), [
    ({}, []),
    ({"align": "sim3", "n_align": 50, "max_diff": 0.006}, ["--align", "sim3", "--n-align", "50", "--max-diff", "0.006"]),
    ({"align": "posyaw", "n_align": "all", "rpe_unit": "f", "all_pairs": True, "scale_k": 4},
     ["--align", "posyaw", "--n-align", "all", "--rpe-unit", "f", "--all-pairs", "--scale-k", "4"]),
    ({"t_offset": 0.004, "rpe_delta": 2.0, "rpe_unit": "m", "sync": "interpolate", "align": "none"},
     ["--t-offset", "0.004", "--rpe-delta", "2", "--rpe-unit", "m", "--sync", "interpolate", "--align", "none"]),
])
def test_options_resolve_as_the_command_does(pair: tuple[Path, Path], tmp_path: Path, options: dict, args: list[str]) -> None:
    gt, est = pair
    task = Task("vio-eval", "D", "E", None, (("gt", str(gt)), ("estimate", str(est))), make_params(options))
    got = run_vio_eval(task)
    want = as_config_keys(cli_estimate(str(gt), str(est), args, tmp_path / "o.json"))
    assert got.result == want
    assert got.protocol["rpe_unit"] == want["rpe"]["unit"] and got.protocol["rpe_delta"] == want["rpe"]["delta"]
    assert got.protocol["aligned_frames"] == want["alignment"]["n"]
    assert "rpg_eval_cfg" not in got.protocol and str(tmp_path) not in json.dumps(got.protocol)


def test_bad_inputs_fail_with_one_line_naming_the_file(pair: tuple[Path, Path], tmp_path: Path) -> None:
    gt, _ = pair
    (tmp_path / "nan.txt").write_text("1000.0 nan 0 0 0 0 0 1\n1000.1 0 0 0 0 0 0 1\n1000.2 1 0 0 0 0 0 1\n")
    with pytest.raises(BadInput) as exc:
        run_vio_eval(Task("vio-eval", "D", "E", 0, (("gt", str(gt)), ("estimate", str(tmp_path / "nan.txt")))))
    assert str(tmp_path / "nan.txt") in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(BadInput, match="no 'gt' input"):
        run_vio_eval(Task("vio-eval", "D", "E", 0, (("estimate", str(gt)),)))
