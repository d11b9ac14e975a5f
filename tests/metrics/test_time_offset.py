"""The time offset from angular rates: known shifts recovered across rates, frames and noise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mavtool.geometry import se3
from mavtool.lie import so3_exp
from mavtool.metrics.checks import EvalInputError
from mavtool.metrics.time_offset import estimate_time_offset
from mavtool.trajectory import Trajectory

A_W = so3_exp(np.array([0.3, -1.0, 2.0]))  # the estimate's world frame, rotated
B_X = so3_exp(np.array([1.0, 0.2, -0.5]))  # and its body frame


def rotation(t: np.ndarray, amp: float = 1.0) -> np.ndarray:
    """A rich rotation: rotation vector a sum of sinusoids [rad]."""
    phi = np.stack([0.6 * np.sin(1.3 * t) + 0.3 * np.sin(3.1 * t + 1), 0.5 * np.sin(0.7 * t + 0.5) + 0.2 * np.sin(4.3 * t),
                    0.8 * np.sin(0.9 * t + 2)], -1)
    return so3_exp(amp * phi)


def traj(t: np.ndarray, R: np.ndarray) -> Trajectory:
    return Trajectory.from_matrices(t, se3(R, np.zeros((len(t), 3))))


def pair(offset: float, seed: int, amp: float = 1.0, noise: float = 1e-3) -> tuple[Trajectory, Trajectory]:
    """Ground truth at 120 Hz; the estimate at 30 Hz whose stamp t_est shows the truth of t_est + offset,
    in other world and body frames, both with orientation noise [rad]."""
    rng = np.random.default_rng(seed)
    tg = np.arange(0.0, 30.0, 1 / 120)
    te = np.arange(0.3, 29.0, 1 / 30) + 0.004
    Rg = rotation(tg, amp) @ so3_exp(rng.normal(0, noise, (len(tg), 3)))
    Re = A_W @ rotation(te + offset, amp) @ B_X @ so3_exp(rng.normal(0, noise, (len(te), 3)))
    return traj(tg, Rg), traj(te, Re)


@pytest.mark.parametrize("offset", [-0.073, 0.041, 0.25])
def test_known_shift_recovered_within_3_ms_and_inside_3_sigma(offset: float) -> None:
    for seed in range(4):
        gt, est = pair(offset, seed)
        r = estimate_time_offset(gt, est)
        assert abs(r.value - offset) < 3e-3, (seed, r)
        assert 0 < r.std < 3e-3 and abs(r.value - offset) < 3 * r.std, (seed, r)
        assert r.method == "angular-rate xcorr+refine"


def test_sign_both_ways_and_roles_swapped() -> None:
    """t_gt = t_est + value: swapping the roles (the fast trajectory as the estimate) flips the sign."""
    gt, est = pair(0.041, 7)
    assert abs(estimate_time_offset(gt, est).value - 0.041) < 3e-3
    assert abs(estimate_time_offset(est, gt).value + 0.041) < 3e-3


def test_too_little_rotation_is_an_error() -> None:
    gt, est = pair(0.041, 1, amp=0.002, noise=1e-5)
    with pytest.raises(EvalInputError, match="too little rotation"):
        estimate_time_offset(gt, est)


def test_offset_outside_the_lag_window_is_an_error() -> None:
    gt, est = pair(0.6, 2)
    with pytest.raises(EvalInputError, match="edge of the"):
        estimate_time_offset(gt, est, max_lag=0.3)


def test_too_short_overlap_is_an_error() -> None:
    gt, est = pair(0.041, 3)
    short = est.take(np.arange(30))  # 1 s
    with pytest.raises(EvalInputError):
        estimate_time_offset(gt, short)


@pytest.mark.parametrize("shift", [-0.073, 0.0, 0.041])
def test_real_euroc_estimate_against_its_ground_truth(shared_data: Path, shift: float) -> None:
    """A real 10 Hz VIO estimate of EuRoC V1_02 against the 200 Hz Vicon ground truth: the two share
    the sensor clock (offset 0), so moving the estimate's stamps by -shift gives shift within 3 ms."""
    from mavtool.io.trajfile import read_trajectory

    d = shared_data / "trajectories"
    gt, est = read_trajectory(d / "V102_groundtruth.csv", "euroc"), read_trajectory(d / "V102.txt", "tum")
    r = estimate_time_offset(gt, Trajectory(est.t - shift, est.p_W, est.q_W_X))
    assert abs(r.value - shift) < 3e-3 and r.std < 3e-3, r
