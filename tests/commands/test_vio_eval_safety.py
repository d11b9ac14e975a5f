"""Issue 14 on ``mavtool vio-eval``: one line and the right exit code for every bad input, warnings
on weak results (stderr and JSON), evo's defaults for KITTI files, protected inputs, whole output sets.

Each failing case asserts the exit code, a single line on stderr and no traceback.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result

from mavtool.cli import cli
from mavtool.io.trajfile import write_kitti, write_trajectory
from mavtool.trajectory import Trajectory
from tests.metrics.test_metrics import wavy
from tests.metrics.test_safety import hover_start

REPO = Path(__file__).resolve().parents[2]


def run(*args: object) -> Result:
    return CliRunner().invoke(cli, ["vio-eval", *map(str, args)])


def one_line(r: Result, code: int, *words: str) -> str:
    """The single stderr line of a run that ended with ``code``; it contains every word."""
    assert r.exit_code == code, (r.exit_code, r.output)
    assert "Traceback" not in r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture
def gt(tmp_path: Path) -> Path:
    write_trajectory(tmp_path / "gt.txt", wavy(n=600, rate=30.0), "tum")
    return tmp_path / "gt.txt"


@pytest.fixture
def est(tmp_path: Path) -> Path:
    write_trajectory(tmp_path / "est.txt", wavy(n=600, rate=30.0), "tum")
    return tmp_path / "est.txt"


def write(tmp_path: Path, name: str, traj: Trajectory, fmt: str = "tum") -> Path:
    write_trajectory(tmp_path / name, traj, fmt)  # type: ignore[arg-type]
    return tmp_path / name


# -- 1. parameters ---------------------------------------------------------------------------
def test_n_align_below_the_method_minimum_is_refused_up_front(gt: Path, est: Path) -> None:
    one_line(run(gt, est, "--n-align", "2"), 2, "n_align = 2", "se3 alignment needs at least 3", "--n-align")
    one_line(run(gt, est, "--n-align", "2", "--align", "sim3"), 2, "needs at least 3")
    r = run(gt, est, "--n-align", "2", "--align", "posyaw")  # a yaw is fixed by two points
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize(
    ("text", "key"),
    [("align: bogus\n", "align"), ("n_align: two\n", "n_align"), ("rpe_delta: .nan\n", "rpe_delta"),
     ("max_diff: -1\n", "max_diff"), ("scale_k: 0\n", "scale_k"), ("colour: red\n", "colour"),
     ("align: se3\nn_align: 2\n", "n_align"), ("rpe_unit: f\nrpe_delta: 0.5\n", "rpe_delta")],
)
def test_config_values_are_checked(gt: Path, est: Path, tmp_path: Path, text: str, key: str) -> None:
    cfg = tmp_path / "p.yaml"
    cfg.write_text(text)
    one_line(run(gt, est, "--config", cfg), 2, str(cfg), f"{key} =")


def test_config_n_align_all_and_unit_f_alone(gt: Path, est: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "p.yaml"
    cfg.write_text("n_align: all\nrpe_unit: f\n")
    out = tmp_path / "r.json"
    r = run(gt, est, "--config", cfg, "--json", out)
    assert r.exit_code == 0 and r.stderr == "", r.output
    e = json.loads(out.read_text())["estimates"][0]
    assert e["alignment"]["n"] == 600 and e["rpe"]["unit"] == "f" and e["rpe"]["delta"] == 1.0


@pytest.mark.parametrize(
    ("args", "option"),
    [(["--rpe-delta", "nan"], "--rpe-delta"), (["--rpe-delta", "0"], "--rpe-delta"), (["--max-diff", "-1"], "--max-diff"),
     (["--max-diff", "inf"], "--max-diff"), (["--t-offset", "nan"], "--t-offset"), (["--scale-k", "0"], "--scale-k"),
     (["--n-align", "1"], "--n-align"), (["--n-align", "x"], "--n-align"), (["--rpe-unit", "f", "--rpe-delta", "2.5"], "--rpe-delta")],
)
def test_flag_values_are_checked(gt: Path, est: Path, args: list[str], option: str) -> None:
    one_line(run(gt, est, *args), 2, option)


# -- 2. gates --------------------------------------------------------------------------------
@pytest.mark.parametrize("gate", ["--fail-ate", "--fail-rpe"])
@pytest.mark.parametrize("value", ["nan", "-1", "inf", "-inf"])
def test_gates_must_be_finite_and_not_negative(gt: Path, est: Path, gate: str, value: str) -> None:
    one_line(run(gt, est, gate, value), 2, gate, "finite number >= 0")


def test_gate_zero_is_a_gate(gt: Path, tmp_path: Path) -> None:
    g = wavy(n=600, rate=30.0)
    wobble = np.zeros_like(g.p_W)
    wobble[:, 2] = 0.01 * np.sin(np.arange(600.0))
    off = write(tmp_path, "off.txt", replace(g, p_W=g.p_W + wobble))
    one_line(run(gt, off, "--fail-ate", "0"), 1, "ATE RMSE")


# -- 3. degenerate data ----------------------------------------------------------------------
def test_too_few_associated_poses(gt: Path, tmp_path: Path) -> None:
    two = write(tmp_path, "two.txt", wavy(n=600, rate=30.0).take(np.arange(2)))
    one_line(run(gt, two), 3, str(two), "only 2 poses", "at least 3")
    one_line(run(two, gt), 3, str(two), "ground truth has only 2 poses")  # the ground truth is named


def test_absurd_coordinates_name_the_broken_file(gt: Path, est: Path, tmp_path: Path) -> None:
    g = wavy(n=600, rate=30.0)
    p = g.p_W.copy()
    p[5] = 1e300
    huge = write(tmp_path, "huge.txt", replace(g, p_W=p))
    one_line(run(gt, huge), 3, str(huge), "1e+09")  # the reader or the metrics refuse it, naming the file
    line = one_line(run(huge, est), 3, str(huge), "1e+09")
    assert str(est) not in line


def test_all_stamps_equal(gt: Path, tmp_path: Path) -> None:
    g = wavy(n=600, rate=30.0)
    same = write(tmp_path, "same.txt", replace(g, t=np.full(600, g.t[10])))
    one_line(run(gt, same), 3, str(same), "all 600 stamps are equal")
    line = one_line(run(same, gt), 3, str(same))
    assert str(gt) + ":" not in line


def test_stationary_estimate_under_sim3(gt: Path, tmp_path: Path) -> None:
    g = wavy(n=600, rate=30.0)
    still = write(tmp_path, "still.txt", replace(g, p_W=np.ones_like(g.p_W)))
    for method in ("sim3", "scale"):
        one_line(run(gt, still, "--align", method), 3, str(still), "does not move", f"{method} scale is undefined")
    one_line(run(still, gt, "--align", "sim3"), 3, str(still), "ground truth does not move")


def test_non_finite_trajectory_file(gt: Path, tmp_path: Path) -> None:
    bad = tmp_path / "nan.txt"
    bad.write_text("1 0 0 0 0 0 0 1\n2 nan 0 0 0 0 0 1\n3 0 0 0 0 0 0 1\n")
    one_line(run(gt, bad), 3, str(bad))


# -- 4. warnings -----------------------------------------------------------------------------
def test_hover_start_warns_on_stderr_and_in_json(tmp_path: Path) -> None:
    g, e = hover_start(0.8, seed=1)
    gt_f, est_f = write(tmp_path, "gt.txt", g), write(tmp_path, "est.txt", e)
    out = tmp_path / "r.json"
    r = run(gt_f, est_f, "--json", out)
    line = one_line(r, 0, "mavtool: warning: est.txt: alignment poorly determined", "--n-align")
    doc = json.loads(out.read_text())["estimates"][0]
    assert doc["warnings"] == [line.removeprefix("mavtool: warning: est.txt: ")]
    r = run(gt_f, est_f, "--n-align", "all", "--json", out)
    assert r.exit_code == 0 and r.stderr == ""
    assert json.loads(out.read_text())["estimates"][0]["warnings"] == []


def test_an_error_after_a_warning_stays_the_only_line(tmp_path: Path) -> None:
    g, e = hover_start(0.8, seed=1)
    gt_f, est_f = write(tmp_path, "gt.txt", g), write(tmp_path, "est.txt", e)  # this one warns
    two = write(tmp_path, "two.txt", g.take(np.arange(2)))
    one_line(run(gt_f, est_f, two), 3, str(two), "only 2 poses")
    kgt, kest = write(tmp_path, "kgt.txt", g, "kitti"), write(tmp_path, "kest.txt", g.take(np.arange(9)), "kitti")
    one_line(run(kgt, kest), 3, str(kest), "give times")  # and no note on frames before it


def test_well_excited_run_is_quiet(gt: Path, tmp_path: Path) -> None:
    g = wavy(n=600, rate=30.0)
    rng = np.random.default_rng(5)
    noisy = write(tmp_path, "noisy.txt", replace(g, p_W=g.p_W + rng.normal(0, 0.003, g.p_W.shape)))
    out = tmp_path / "r.json"
    r = run(gt, noisy, "--json", out)
    assert r.exit_code == 0 and r.stderr == "", r.stderr
    assert json.loads(out.read_text())["estimates"][0]["warnings"] == []


def test_few_rpe_pairs_warn(tmp_path: Path) -> None:
    g = wavy(n=60, rate=20.0)  # 2.95 s: 5 pairs of 0.5 s
    gt_f, est_f = write(tmp_path, "gt.txt", g), write(tmp_path, "est.txt", g)
    out = tmp_path / "r.json"
    r = run(gt_f, est_f, "--json", out, "--plot", tmp_path / "plots")
    assert r.exit_code == 0
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("plot: ")]
    assert lines == ["mavtool: warning: est.txt: RPE over 0.5 s from only 5 pairs (fewer than 10): weak statistics;"
                     " a shorter --rpe-delta or --all-pairs gives more"]
    assert "only 5 pairs" in json.loads(out.read_text())["estimates"][0]["warnings"][0]
    # no pair at all (0.35 s against 0.5 s): still plotted, the RPE undefined, a gate on it fails
    g = wavy(n=8, rate=20.0)
    gt_f, est_f = write(tmp_path, "gt.txt", g), write(tmp_path, "est.txt", g)
    r = run(gt_f, est_f, "--json", out, "--plot", tmp_path / "plots", "--scale-k", "2", "--fail-rpe", "1")
    assert r.exit_code == 1 and "Traceback" not in r.output
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("plot: ")]
    assert lines == ["mavtool: warning: est.txt: RPE over 0.5 s from only 0 pairs (fewer than 10): weak statistics;"
                     " a shorter --rpe-delta or --all-pairs gives more", "mavtool: gate failed: est.txt: no RPE pairs to gate on"]
    assert json.loads(out.read_text())["estimates"][0]["rpe"]["trans"]["n"] == 0


def test_stationary_estimate_under_se3_warns_without_numpy_warnings(gt: Path, tmp_path: Path) -> None:
    g = wavy(n=600, rate=30.0)
    still = write(tmp_path, "still.txt", replace(g, p_W=np.ones_like(g.p_W)))
    r = run(gt, still)
    assert r.exit_code == 0 and "Traceback" not in r.output
    assert "RuntimeWarning" not in r.stderr and "numpy" not in r.stderr
    assert "rotation is not determined" in r.stderr
    assert all(line.startswith("mavtool: warning: ") for line in r.stderr.strip().splitlines())


def test_kitti_estimate_against_a_timestamped_ground_truth(gt: Path, tmp_path: Path) -> None:
    g = wavy(n=600, rate=30.0)
    k500 = write(tmp_path, "k500.txt", g.take(np.arange(500)), "kitti")
    one_line(run(gt, k500), 3, str(k500), "no stamps", "600 poses and the estimate 500", "give times")
    k600 = write(tmp_path, "k600.txt", g, "kitti")
    out = tmp_path / "r.json"
    line = one_line(run(gt, k600, "--json", out), 0, "warning", "paired with the ground truth by index (600 poses)")
    assert json.loads(out.read_text())["estimates"][0]["warnings"] == [line.split("k600.txt: ", 1)[1]]
    # the reverse: a KITTI ground truth without times against a TUM estimate of other length
    kgt = write(tmp_path, "kgt.txt", g, "kitti")
    short = write(tmp_path, "short.txt", g.take(np.arange(300)))
    one_line(run(kgt, short, "--rpe-unit", "f"), 3, str(kgt), "ground truth has no stamps", "give times")


# -- 5. defaults evo users expect --------------------------------------------------------------
def test_kitti_without_times_uses_frames(tmp_path: Path) -> None:
    g = wavy(n=600, rate=30.0)
    kgt, kest = write(tmp_path, "gt.txt", g, "kitti"), write(tmp_path, "est.txt", g, "kitti")
    out = tmp_path / "r.json"
    one_line(run(kgt, kest, "--json", out), 0, "mavtool: note:", "RPE over 1 frame", "--gt-times")
    doc = json.loads(out.read_text())
    assert doc["params"]["rpe_unit"] == "f" and doc["params"]["rpe_delta"] == 1.0
    assert doc["estimates"][0]["rpe"]["trans"]["n"] == 599  # frames (0, 1), (1, 2), ..., (598, 599)
    one_line(run(kgt, kest, "--rpe-delta", "3", "--json", out), 0, "RPE over 3 frames")
    assert json.loads(out.read_text())["estimates"][0]["rpe"]["trans"]["n"] == 199
    one_line(run(kgt, kest, "--rpe-delta", "0.5"), 2, "not a whole number of frames", "--gt-times")
    one_line(run(kgt, kest, "--rpe-unit", "s"), 2, "cannot go by seconds", "--gt-times")
    r = run(kgt, kest, "--rpe-unit", "f", "--json", out)  # chosen by the user: no note
    assert r.exit_code == 0 and r.stderr == ""
    write_kitti(tmp_path / "gt_t.txt", g, times=tmp_path / "times.txt")  # with times: seconds, as for TUM
    r = run(tmp_path / "gt_t.txt", kest, "--gt-times", tmp_path / "times.txt", "--json", out)
    assert r.exit_code == 0, r.output
    assert json.loads(out.read_text())["params"]["rpe_unit"] == "s"


def test_rpe_unit_f_alone_takes_one_frame(gt: Path, est: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    r = run(gt, est, "--rpe-unit", "f", "--json", out)
    assert r.exit_code == 0 and r.stderr == "", r.output
    rpe = json.loads(out.read_text())["estimates"][0]["rpe"]
    assert rpe["unit"] == "f" and rpe["delta"] == 1.0 and rpe["trans"]["n"] == 599


# -- 6. input files ------------------------------------------------------------------------------
@pytest.mark.parametrize("option", ["--gt-times", "--gt-extrinsic", "--est-extrinsic", "--config"])
def test_missing_input_files_exit_3(gt: Path, est: Path, tmp_path: Path, option: str) -> None:
    missing = tmp_path / "missing.yaml"
    one_line(run(gt, est, option, missing), 3, str(missing), option, "no such file")
    one_line(run(gt, est, option, tmp_path), 3, option, "folder")


def test_missing_trajectory_files_exit_3(gt: Path, est: Path, tmp_path: Path) -> None:
    one_line(run(tmp_path / "none.txt", est), 3, "none.txt")
    one_line(run(gt, tmp_path / "none.txt"), 3, "none.txt")


@pytest.mark.parametrize("option", ["--gt-extrinsic", "--est-extrinsic", "--config"])
@pytest.mark.parametrize("content", [bytes(range(256)), "T_M_C: caf\xe9\n".encode("latin-1")], ids=["binary", "latin1"])
def test_non_text_files_exit_3(gt: Path, est: Path, tmp_path: Path, option: str, content: bytes) -> None:
    f = tmp_path / "x.yaml"
    f.write_bytes(content)
    one_line(run(gt, est, option, f), 3, str(f), "UTF-8")


@pytest.mark.parametrize(
    ("matrix", "words"),
    [([[float("nan"), 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "NaN"),
     (np.diag([1.0, 2.0, 1.0, 1.0]).tolist(), "not a rigid transform"),
     ([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "not a rigid transform")],  # a reflection
)
@pytest.mark.parametrize("option", ["--gt-extrinsic", "--est-extrinsic"])
def test_bad_transforms_exit_3(gt: Path, est: Path, tmp_path: Path, matrix: list, words: str, option: str) -> None:
    f = tmp_path / "T.json"
    f.write_text(json.dumps({"T_M_C": matrix}).replace("NaN", "NaN"))
    one_line(run(gt, est, option, f), 3, str(f), words)


def test_gt_times_needs_a_kitti_ground_truth(gt: Path, est: Path, tmp_path: Path) -> None:
    times = tmp_path / "times.txt"
    times.write_text("\n".join(str(i) for i in range(600)))
    one_line(run(gt, est, "--gt-times", times), 2, "--gt-times is for a KITTI ground truth")


# -- 7. outputs -----------------------------------------------------------------------------------
def test_outputs_never_overwrite_inputs(gt: Path, est: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "p.yaml"
    cfg.write_text("align: se3\n")
    T = tmp_path / "T.json"
    T.write_text(json.dumps(np.eye(4).tolist()))
    inputs = [gt, est, cfg, T]
    before = [digest(p) for p in inputs]
    for target in inputs:
        one_line(run(gt, est, "--config", cfg, "--gt-extrinsic", T, "--json", target), 2, "--json", "input")
    one_line(run(gt, est, "--plot", gt), 2, "--plot")
    plots = tmp_path / "plots"
    plots.mkdir()
    inside = write(plots, "trajectories.png", wavy(n=600, rate=30.0))  # a trajectory where a plot goes
    before.append(digest(inside))
    one_line(run(inside, est, "--plot", plots), 2, "--plot", "input")
    assert [digest(p) for p in [*inputs, inside]] == before


def test_log_topic_inputs_are_protected(tmp_path: Path) -> None:
    log = tmp_path / "vio_lab.mcap"
    shutil.copy(REPO / "data" / "sample" / "vio_lab.mcap", log)
    before = digest(log)
    one_line(run(f"{log}:/vrpn_client_node/mav/pose", f"{log}:/truth/camera_pose", "--json", log), 2, "--json", "input")
    one_line(run(tmp_path / "x.txt", f"{log}:/truth/camera_pose", "--json", log), 2, "--json")
    assert digest(log) == before


def test_unwritable_outputs_exit_3_before_work(gt: Path, est: Path, tmp_path: Path) -> None:
    one_line(run(gt, est, "--json", gt / "r.json"), 3, "--json")  # a file where a folder is needed
    one_line(run(gt, est, "--plot", est), 2, "--plot")  # the estimate itself
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    one_line(run(gt, est, "--plot", blocker), 3, "--plot", "a folder is needed")


def test_interrupted_plot_leaves_no_partial_set(gt: Path, est: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mavtool.metrics.trajectory_plots as plots

    calls = []
    original = plots._save

    def save_then_stop(fig: object, path: Path) -> Path:
        calls.append(path.name)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return original(fig, path)

    monkeypatch.setattr(plots, "_save", save_then_stop)
    out_dir, out = tmp_path / "plots", tmp_path / "r.json"
    r = run(gt, est, "--plot", out_dir, "--json", out)
    assert r.exit_code == 130
    assert calls == ["trajectories.png", "ate_over_time.png"]
    assert not out.exists() and not out_dir.exists()  # neither the first plot, the JSON nor the folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["est.txt", "gt.txt"]
