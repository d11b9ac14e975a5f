"""``mavtool vio`` end to end on a short synthetic log, and its usage and bad-input exits."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.cli import cli

#: the synthetic log: vio-lab, 2 s, 15 Hz stereo
DURATION, IR_RATE = 2.0, 15.0


@pytest.fixture(scope="module")
def lab_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from mavtool.sim.generate import SynthOptions, synthesize
    from mavtool.sim.scenarios import get_scenario

    scene = get_scenario("vio-lab")
    scene = dataclasses.replace(scene, rig=dataclasses.replace(scene.rig, depth_rate_hz=None, ir_rate_hz=IR_RATE))
    out = tmp_path_factory.mktemp("vio") / "lab.mcap"
    synthesize(scene, out, SynthOptions(duration_s=DURATION, seed=0, show_progress=False))
    return out


def run_cli(args: list[str]) -> tuple[int, str, str]:
    res = CliRunner().invoke(cli, ["vio", *args], catch_exceptions=False)
    return res.exit_code, res.stdout, res.stderr


def test_missing_log_is_bad_input_in_one_line(tmp_path: Path) -> None:
    code, out, err = run_cli([str(tmp_path / "nope.mcap"), "--out", str(tmp_path / "est.txt")])
    assert code == 3 and out == ""
    assert err.strip().splitlines() == [f"mavtool: error: {tmp_path / 'nope.mcap'}: LOG: no such file or folder"]
    assert list(tmp_path.iterdir()) == []


def test_missing_ground_truth_is_bad_input_before_the_log_is_read(tmp_path: Path) -> None:
    log = tmp_path / "not_a_log.mcap"
    log.write_bytes(b"not read: the ground truth is checked first")
    code, out, err = run_cli([str(log), "--eval", str(tmp_path / "gt.txt"), "--json", str(tmp_path / "r.json")])
    assert code == 3 and out == ""
    assert err.strip().splitlines() == [f"mavtool: error: {tmp_path / 'gt.txt'}: no such trajectory file"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not_a_log.mcap"]


def test_usage_errors_come_before_the_log_is_read(tmp_path: Path) -> None:
    log = tmp_path / "not_a_log.mcap"
    log.write_bytes(b"not read: every case below stops before the log is opened")
    code, _, err = run_cli([str(log), "--set", "filter.no_such_key=3"])
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "filter.no_such_key" in err and "not a parameter of FilterParams" in err
    code, _, err = run_cli([str(log), "--set", "filter.max_clones=1"])
    assert code == 2 and "filter.max_clones = 1: must be in [3, 60]" in err
    code, _, err = run_cli([str(log), "--fail-ate", "0.1"])
    assert code == 2 and err.strip() == "mavtool: usage error: --fail-ate needs --eval GT (a ground truth to evaluate against)"
    code, _, err = run_cli([str(log), "--out", str(log)])
    assert code == 2 and "would overwrite the input" in err
    cfg = tmp_path / "vio.yaml"
    cfg.write_text("filter:\n  min_track: 20\n  max_clones: 10\n")
    code, _, err = run_cli([str(log), "--config", str(cfg)])
    assert code == 2 and "min_track" in err and str(cfg) in err


def test_vio_end_to_end_with_every_output(lab_log: Path, tmp_path: Path) -> None:
    from mavtool.io.log import open_log
    from mavtool.io.trajfile import read_tum
    from mavtool.odometry.plots import PLOT_NAMES

    est, js, viz, plots = tmp_path / "est.txt", tmp_path / "vio.json", tmp_path / "vio.mcap", tmp_path / "plots"
    gt = f"{lab_log}:/truth/imu_state"
    code, out, err = run_cli([str(lab_log), "--out", str(est), "--json", str(js), "--mcap-out", str(viz),
                              "--eval", gt, "--plot", str(plots), "--quiet"])
    assert code == 0, err
    assert "real-time factor" in out and "ATE (Eq. 4-6)" in out and "Scale error" in out
    doc = json.loads(js.read_text())
    assert set(doc) == {"frames", "resets", "runtime_ms", "features", "zupt_frames", "init", "warnings", "params",
                        "input", "realtime", "eval", "outputs"}
    assert set(doc["runtime_ms"]) >= {"median", "p95", "front_end_median", "filter_median"}
    assert set(doc["input"]) >= {"path", "topics", "calibration", "time_shift"}
    assert set(doc["params"]) == {"imu", "frontend", "filter", "triangulation"}
    assert doc["outputs"] == {"out": str(est), "json": str(js), "mcap_out": str(viz),
                              "plot": [str(plots / n) for n in PLOT_NAMES]}
    with open_log(lab_log) as log:
        pairs = log.topics["/camera/infra1/image_rect_raw"].count
    assert pairs == round(DURATION * IR_RATE)
    assert doc["frames"] + doc["init"]["skipped_frames"] == pairs
    traj = read_tum(est)
    assert len(traj) == doc["frames"]
    with open_log(viz) as log:
        assert log.topics["/vio/odometry"].count == doc["frames"] and log.topics["/vio/path"].count == 1
        first = next(iter(log.messages(["/vio/odometry"]))).decode()
    np.testing.assert_allclose([first.pose.pose.position.x, first.pose.pose.position.y, first.pose.pose.position.z],
                               traj.p_W[0], atol=1e-12)
    # --eval is vio-eval on the estimate: the same ATE as vio-eval run on the TUM file
    ate = doc["eval"]["estimates"][0]["ate"]["trans"]["rmse"]
    assert math.isfinite(ate) and ate < 0.05  # about 5 mm on this log; the goal is 0.15 m over 60 s
    res = CliRunner().invoke(cli, ["vio-eval", gt, str(est), "--json", str(tmp_path / "eval.json")])
    assert res.exit_code == 0, res.output
    again = json.loads((tmp_path / "eval.json").read_text())["estimates"][0]["ate"]["trans"]["rmse"]
    assert again == pytest.approx(ate, rel=1e-6)
    assert sorted(p.name for p in plots.iterdir()) == sorted(PLOT_NAMES)


def test_ate_gate_fails_with_exit_1_and_keeps_the_outputs(lab_log: Path, tmp_path: Path) -> None:
    est = tmp_path / "est.txt"
    code, _, err = run_cli([str(lab_log), "--out", str(est), "--eval", f"{lab_log}:/truth/imu_state",
                            "--fail-ate", "1e-6", "--quiet"])
    assert code == 1
    assert err.splitlines()[-1].startswith("mavtool: gate failed: vio: ATE RMSE")
    assert est.is_file()


def test_parameters_config_then_input_imu_noise_then_set(tmp_path: Path) -> None:
    from mavtool.commands.vio import resolve_vio_params
    from mavtool.vio.params import ImuParams

    kalibr = ImuParams(gyro_white=2e-3, gyro_walk=3e-5, accel_white=2e-2, accel_walk=4e-3, gravity=9.7)
    p = resolve_vio_params(None, (), kalibr)
    assert (p.imu.gyro_white, p.imu.gyro_walk, p.imu.accel_white, p.imu.accel_walk) == (2e-3, 3e-5, 2e-2, 4e-3)
    assert p.imu.gravity == ImuParams().gravity  # only the four densities come from the input
    cfg = tmp_path / "vio.yaml"
    cfg.write_text("imu:\n  accel_white: 0.05\nfilter:\n  max_clones: 15\n")
    p = resolve_vio_params(str(cfg), (), kalibr)  # the config has an imu section: it wins whole
    assert p.imu.accel_white == 0.05 and p.imu.gyro_white == ImuParams().gyro_white and p.filter.max_clones == 15
    cfg.write_text("filter:\n  max_clones: 15\n")
    p = resolve_vio_params(str(cfg), ("imu.gyro_white=0.01",), kalibr)  # --set over the input's
    assert p.imu.gyro_white == 0.01 and p.imu.accel_white == 2e-2 and p.filter.max_clones == 15
