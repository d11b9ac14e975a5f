"""``mavtool vio-eval`` end to end on files it writes itself: tables, JSON schema, plots, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.cli import cli
from mavtool.io.trajfile import write_trajectory
from mavtool.trajectory import Trajectory
from tests.metrics.test_metrics import wavy

REPO = Path(__file__).resolve().parents[2]
STATS = {"rmse", "mean", "median", "std", "min", "max", "n"}


@pytest.fixture
def files(tmp_path: Path) -> tuple[Path, Path, Path]:
    gt = wavy(n=600, rate=30.0)
    drift = np.array([0.01, 0.0, 0.0])
    est = Trajectory(gt.t, gt.p_W + (gt.t - gt.t[0])[:, None] * drift, gt.q_W_X)
    offset = Trajectory(gt.t, gt.p_W + [0.0, 0.2, 0.0], gt.q_W_X)
    write_trajectory(tmp_path / "gt.txt", gt, "tum")
    write_trajectory(tmp_path / "drift.txt", est, "tum")
    write_trajectory(tmp_path / "offset.csv", offset, "euroc")
    return tmp_path / "gt.txt", tmp_path / "drift.txt", tmp_path / "offset.csv"


def test_json_schema_and_values(files: tuple[Path, Path, Path], tmp_path: Path) -> None:
    gt, drift, offset = files
    out = tmp_path / "r.json"
    res = CliRunner().invoke(cli, ["vio-eval", str(gt), str(drift), str(offset), "--align", "none", "--json", str(out), "--plot", str(tmp_path / "plots")])
    assert res.exit_code == 0, res.output
    assert "ATE" in res.output and "RPE over 0.5 s" in res.output and "Scale error" in res.output
    doc = json.loads(out.read_text())
    a, b = doc["estimates"]
    assert set(a) == {"label", "source", "matched", "alignment", "ate", "rpe", "scale_error", "warnings"}
    assert set(a["alignment"]) == {"method", "n", "rotation", "translation", "scale"}
    assert set(a["ate"]["trans"]) == STATS and set(a["rpe"]["rot_deg"]) == STATS
    assert set(a["rpe"]) == {"delta", "unit", "all_pairs", "trans", "rot_deg"}
    assert set(a["scale_error"]) == {"k", "mean", "variance", "ratios"}
    assert a["matched"] == 600 and b["matched"] == 600
    assert a["rpe"]["trans"]["mean"] == pytest.approx(0.01 * 0.5, rel=1e-3)  # 1 cm/s drift over 0.5 s
    assert b["ate"]["trans"]["max"] == pytest.approx(0.2, rel=1e-9)  # the EuRoC file is 20 cm off
    for name in ("trajectories.png", "ate_over_time.png", "rpe_box.png"):
        assert (tmp_path / "plots" / name).stat().st_size > 10_000


def test_alignment_defaults_to_se3_first_100(files: tuple[Path, Path, Path], tmp_path: Path) -> None:
    gt, _, offset = files
    out = tmp_path / "r.json"
    res = CliRunner().invoke(cli, ["vio-eval", str(gt), str(offset), "--json", str(out)])
    assert res.exit_code == 0, res.output
    est = json.loads(out.read_text())["estimates"][0]
    assert est["alignment"]["method"] == "se3" and est["alignment"]["n"] == 100
    assert est["ate"]["trans"]["max"] < 1e-9  # a pure offset is removed by the alignment


def test_gate_exit_code(files: tuple[Path, Path, Path]) -> None:
    gt, drift, _ = files
    res = CliRunner().invoke(cli, ["vio-eval", str(gt), str(drift), "--align", "none", "--fail-ate", "0.001"])
    assert res.exit_code == 1
    res = CliRunner().invoke(cli, ["vio-eval", str(gt), str(drift), "--align", "none", "--fail-ate", "10"])
    assert res.exit_code == 0


def test_usage_and_bad_input_exit_codes(files: tuple[Path, Path, Path], tmp_path: Path) -> None:
    gt, drift, _ = files
    assert CliRunner().invoke(cli, ["vio-eval", str(gt)]).exit_code == 2
    assert CliRunner().invoke(cli, ["vio-eval", str(gt), str(drift), "--n-align", "x"]).exit_code == 2
    bad = tmp_path / "bad.txt"
    bad.write_text("1 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n")
    proc = subprocess.run([sys.executable, "-m", "mavtool.cli", "vio-eval", str(gt), str(bad)], capture_output=True, text=True)
    assert proc.returncode == 3
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "time going backwards" in lines[0] and str(bad) in lines[0]
    far = tmp_path / "far.txt"
    far.write_text("5 0 0 0 0 0 0 1\n6 0 0 0 0 0 0 1\n")
    res = CliRunner().invoke(cli, ["vio-eval", str(gt), str(far)])
    assert res.exit_code == 3 and "matched" in res.output


def test_cli_import_is_light() -> None:
    code = "import sys, mavtool.cli; bad = [m for m in ('matplotlib', 'cv2', 'casadi', 'scipy', 'rosbags') if m in sys.modules]; print(bad)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"


def test_readme_sample_runs(tmp_path: Path) -> None:
    d = REPO / "data" / "tum_fr1_xyz"
    out = tmp_path / "r.json"
    res = CliRunner().invoke(cli, ["vio-eval", str(d / "groundtruth.txt"), str(d / "rgbdslam.txt"), "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert json.loads(out.read_text())["estimates"][0]["matched"] > 700


def test_n_align_all_and_config_file(files: tuple[Path, Path, Path], tmp_path: Path) -> None:
    gt, drift, _ = files
    out = tmp_path / "r.json"
    res = CliRunner().invoke(cli, ["vio-eval", str(gt), str(drift), "--n-align", "all", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert json.loads(out.read_text())["estimates"][0]["alignment"]["n"] == 600
    cfg = tmp_path / "p.yaml"
    cfg.write_text("align: sim3\nn_align: 50\nrpe_delta: 1.0\n")
    res = CliRunner().invoke(cli, ["vio-eval", str(gt), str(drift), "--config", str(cfg), "--rpe-delta", "2", "--json", str(out)])
    assert res.exit_code == 0, res.output
    est = json.loads(out.read_text())["estimates"][0]
    assert est["alignment"]["method"] == "sim3" and est["alignment"]["n"] == 50
    assert est["rpe"]["delta"] == 2.0  # the command line overrides the file


def test_sample_log_mocap_ground_truth_matches_truth(tmp_path: Path) -> None:
    """README's first command: mocap marker poses moved to the camera with T_M_C reproduce the
    true camera poses to the declared mocap noise (interpolated half-way between two 150 Hz
    samples: per-axis sigma / sqrt(2), so an rms norm of sigma sqrt(3/2))."""
    log = REPO / "data" / "sample" / "vio_lab.mcap"
    truth = json.loads((REPO / "data" / "sample" / "vio_lab.mcap.truth.json").read_text())
    out = tmp_path / "r.json"
    args = [
        "vio-eval", f"{log}:/vrpn_client_node/mav/pose", f"{log}:/truth/camera_pose",
        "--gt-extrinsic", f"{log}.truth.json", "--t-offset", str(truth["timeshift_cam_imu_s"]), "--sync", "interpolate",
        "--plot", str(tmp_path / "plots"), "--json", str(out),
    ]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    est = json.loads(out.read_text())["estimates"][0]
    expected = truth["mocap"]["position_noise_m"] * np.sqrt(1.5)
    assert 0.6 * expected < est["ate"]["trans"]["rmse"] < 1.4 * expected
    # without the extrinsic the marker frame (8 cm from the camera) leaves millimetres after alignment
    res = CliRunner().invoke(cli, args[:3] + args[5:])
    assert res.exit_code == 0, res.output
    assert json.loads(out.read_text())["estimates"][0]["ate"]["trans"]["rmse"] > 5 * expected


def test_extrinsic_file_layouts(tmp_path: Path) -> None:
    from mavtool.errors import BadInput
    from mavtool.io.extrinsics import read_transform

    T = np.eye(4)
    T[:3, 3] = [0.1, 0.2, 0.3]
    (tmp_path / "a.json").write_text(json.dumps(T.tolist()))
    (tmp_path / "b.yaml").write_text("T_M_C:\n  matrix: " + json.dumps(T.tolist()) + "\n  frames_used: 3\n")
    for name in ("a.json", "b.yaml"):
        np.testing.assert_array_equal(read_transform(tmp_path / name), T)
    bad = T.copy()
    bad[0, 0] = 2.0
    (tmp_path / "c.json").write_text(json.dumps({"T_M_C": bad.tolist()}))
    with pytest.raises(BadInput, match="not a rigid transform"):
        read_transform(tmp_path / "c.json")
    (tmp_path / "d.json").write_text("{}")
    with pytest.raises(BadInput, match="no transform found"):
        read_transform(tmp_path / "d.json")


def test_right_multiplied_moves_the_frame() -> None:
    gt = wavy(n=50)
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 1.0]
    moved = gt.right_multiplied(T)
    np.testing.assert_allclose(moved.p_W, gt.p_W + gt.R_W_X[:, :, 2], atol=1e-12)
    np.testing.assert_allclose(moved.R_W_X, gt.R_W_X)


def _rich_rotation(t: np.ndarray) -> np.ndarray:
    from mavtool.lie import so3_exp

    phi = np.stack([0.6 * np.sin(1.3 * t) + 0.3 * np.sin(3.1 * t + 1), 0.5 * np.sin(0.7 * t + 0.5) + 0.2 * np.sin(4.3 * t),
                    0.8 * np.sin(0.9 * t + 2)], -1)
    return so3_exp(phi)


def test_t_offset_auto_recovers_a_known_shift_and_is_used(tmp_path: Path) -> None:
    """An estimate at 30 Hz whose stamp t shows the truth (120 Hz) of t + 41 ms: --t-offset auto
    reports 41 ms (within 3 ms) and, applied before association, leaves a near-zero ATE; without
    the flag the JSON has no time_offset key and the shift shows in the ATE."""
    from mavtool.trajectory import Trajectory

    off = 0.041
    tg = np.arange(0.0, 30.0, 1 / 120)
    te = np.arange(0.5, 29.0, 1 / 30)

    def pose(t: np.ndarray) -> Trajectory:
        p = np.stack([np.sin(0.5 * t), np.cos(0.3 * t), 0.2 * np.sin(t)], -1)
        T = np.tile(np.eye(4), (len(t), 1, 1))
        T[:, :3, :3], T[:, :3, 3] = _rich_rotation(t), p
        return Trajectory.from_matrices(t, T)

    gt_f, est_f = tmp_path / "gt.txt", tmp_path / "est.txt"
    write_trajectory(gt_f, pose(tg), "tum")
    shifted = pose(te + off)
    write_trajectory(est_f, Trajectory(te, shifted.p_W, shifted.q_W_X), "tum")
    out = tmp_path / "r.json"
    res = CliRunner().invoke(cli, ["vio-eval", str(gt_f), str(est_f), "--t-offset", "auto", "--sync", "interpolate",
                                   "--json", str(out)])
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    e = doc["estimates"][0]
    assert abs(e["time_offset"]["value"] - off) < 3e-3 and 0 < e["time_offset"]["std"] < 3e-3
    assert e["time_offset"]["method"] == "angular-rate xcorr+refine" and doc["params"]["t_offset"] == "auto"
    assert "time offset est" in res.output and "ms" in res.output
    assert e["ate"]["trans"]["rmse"] < 2e-3
    res = CliRunner().invoke(cli, ["vio-eval", str(gt_f), str(est_f), "--sync", "interpolate", "--json", str(out)])
    e = json.loads(out.read_text())["estimates"][0]
    assert "time_offset" not in e and e["ate"]["trans"]["rmse"] > 5e-3


def test_t_offset_auto_without_rotation_is_bad_input(tmp_path: Path) -> None:
    from mavtool.trajectory import Trajectory

    t = np.arange(0.0, 20.0, 0.01)
    p = np.stack([np.sin(t), np.cos(t), 0 * t], -1)
    still = Trajectory(t, p, np.tile([1.0, 0, 0, 0], (len(t), 1)))
    gt_f, est_f = tmp_path / "gt.txt", tmp_path / "est.txt"
    write_trajectory(gt_f, still, "tum")
    write_trajectory(est_f, still, "tum")
    res = CliRunner().invoke(cli, ["vio-eval", str(gt_f), str(est_f), "--t-offset", "auto"])
    assert res.exit_code == 3 and "too little rotation" in res.output and "--t-offset" in res.output, res.output


def test_t_offset_auto_refuses_what_the_sample_cannot_tell(tmp_path: Path) -> None:
    """The 2.5 s sample turns too little for a time offset (its true camera-IMU shift is 6.8 ms):
    --t-offset auto is bad input naming the option, not a number with an infinite std."""
    log = REPO / "data" / "sample" / "vio_lab.mcap"
    out = tmp_path / "r.json"
    res = CliRunner().invoke(cli, [
        "vio-eval", f"{log}:/vrpn_client_node/mav/pose", f"{log}:/truth/camera_pose", "--gt-extrinsic", f"{log}.truth.json",
        "--t-offset", "auto", "--sync", "interpolate", "--json", str(out),
    ])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 3 and not out.exists(), res.output
    assert "time offset is not determined" in lines[-1] and lines[-1].endswith("give --t-offset in seconds")
