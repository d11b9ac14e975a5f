"""Static initialisation on synthetic still data and on the EuRoC stationary snippet."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mavtool.vio.params import ImuParams
from mavtool.vio.propagate import ImuSamples
from mavtool.vio.static_init import static_init, still_window

PRM = ImuParams()


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(u @ v / np.linalg.norm(u) / np.linalg.norm(v), -1, 1))))


def test_static_init_on_synthetic_still_data() -> None:
    rng = np.random.default_rng(0)
    rate, n = 200.0, 600
    t = np.arange(n) / rate
    R_true = Rotation.from_euler("ZYX", [0.7, 0.2, -0.15]).as_matrix()  # yaw, pitch, roll
    bg = np.array([0.004, -0.006, 0.002])
    sw, sa = 2e-3, 2e-2
    w = bg + rng.normal(size=(n, 3)) * sw
    a = R_true.T @ np.array([0.0, 0.0, 9.81]) + rng.normal(size=(n, 3)) * sa
    # first 0.5 s moving: the still window starts after it
    w[:100] += rng.normal(size=(100, 3)) * 0.5
    init = static_init(ImuSamples(t, w, a), PRM)
    i0, i1 = init.window
    assert i0 >= 100
    m = i1 - i0
    assert np.all(np.abs(init.state.b_g - bg) < 4 * sw / np.sqrt(m))
    # gravity direction in I within 0.1 deg; yaw is set to 0
    assert _angle_deg(init.state.R.T @ np.array([0.0, 0.0, 1.0]), R_true.T @ np.array([0.0, 0.0, 1.0])) < 0.1
    R = init.state.R
    assert abs(np.arctan2(R[1, 0], R[0, 0])) < 1e-12
    np.testing.assert_allclose(init.state.v, 0.0)
    assert np.all(np.linalg.eigvalsh(init.P0) > 0)


def test_no_still_window_is_reported() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(400) / 200.0
    s = ImuSamples(t, rng.normal(size=(400, 3)), rng.normal(size=(400, 3)))
    assert still_window(s, PRM) is None


def test_static_init_on_euroc_stationary_snippet(shared_data: Path) -> None:
    EUROC = shared_data / "euroc" / "V1_01_easy_micro" / "mav0"
    if not EUROC.is_dir():
        pytest.skip("euroc/V1_01_easy_micro is absent from the shared data")
    imu = np.loadtxt(EUROC / "imu0" / "data.csv", delimiter=",", comments="#")
    gt = np.loadtxt(EUROC / "state_groundtruth_estimate0" / "data.csv", delimiter=",", comments="#")
    t = (imu[:, 0] - imu[0, 0]) * 1e-9
    keep = t < 4.5  # the MAV stands still for the first ~5 s
    s = ImuSamples(t[keep], imu[keep, 1:4], imu[keep, 4:7])
    init = static_init(s, PRM)
    assert np.all(np.abs(init.state.b_g - gt[0, 11:14]) < 0.003)
    # ground-truth gravity direction in the IMU frame: R_W_S^T e_z (q wxyz in columns 4..7)
    q = gt[0, 4:8]
    R_gt = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    assert _angle_deg(init.state.R.T @ np.array([0.0, 0.0, 1.0]), R_gt.T @ np.array([0.0, 0.0, 1.0])) < 1.0
