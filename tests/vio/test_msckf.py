"""The MSCKF loop on a feature-level world (exact poses, landmarks on the room's walls)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from mavtool.vio.msckf import Msckf, initial_from_state
from mavtool.vio.params import FilterParams, VioParams
from tests.vio.msckf_world import CALIB, FLIGHT, STILL, World, make_world

BMI055 = (1.143e-4, 1.317e-3)  # white-noise densities of gyro (rad/s/sqrt(Hz)), accel (m/s^2/sqrt(Hz))


def run(world: World, params: VioParams, first: int = 0) -> tuple[Msckf, list[dict[str, object]]]:
    k0 = world.index(world.frames[first].stamp) - 1
    filt = Msckf(CALIB, params, initial_from_state(world.state_at(k0), params))
    out = []
    for fr in world.frames[first:]:
        filt.propagate(world.imu, fr.stamp)
        rep = filt.step(fr, world.imu)
        k = world.index(fr.stamp)
        dth = Rotation.from_matrix(filt.x.R.T @ world.truth.R_W_X[k]).as_rotvec()
        dp = world.truth.p_W[k] - filt.x.p
        out.append({"k": k, "dth": dth, "dp": dp, "P": filt.pose_covariance(), "rep": rep,
                    "clones": len(filt.clones), "dim": filt.P.shape[0], "v": filt.x.v.copy()})
    return filt, out


@pytest.fixture(scope="module")
def exact() -> World:
    return make_world(FLIGHT, 6.0)


def test_exact_data_track_the_truth(exact: World) -> None:
    _filt, out = run(exact, VioParams())
    assert max(np.linalg.norm(o["dp"]) for o in out) < 2e-3  # m
    assert max(np.linalg.norm(o["dth"]) for o in out) < np.radians(0.05)
    # every track is used when it ends or reaches the oldest clone: updates in most frames
    assert np.mean([o["rep"].used > 0 for o in out[3:]]) > 0.6
    assert not any(o["rep"].reset for o in out)


def test_window_and_covariance_dimensions(exact: World) -> None:
    params = VioParams(filter=FilterParams(max_clones=6, min_track=3))
    _, out = run(exact, params)
    assert max(o["clones"] for o in out) == 6
    assert all(o["dim"] == 15 + 6 * o["clones"] for o in out)


def test_fej_and_standard_jacobians_agree_on_exact_data(exact: World) -> None:
    params = VioParams(filter=FilterParams(fej=False))
    _, out = run(exact, params)
    assert max(np.linalg.norm(o["dp"]) for o in out) < 2e-3


def test_biases_are_estimated(exact: World) -> None:
    world = make_world(FLIGHT, 8.0, b_g=(0.003, -0.002, 0.001), b_a=(0.05, -0.03, 0.04))
    filt, out = run(world, VioParams())
    assert np.linalg.norm(filt.x.b_g - world.b_g) < 3e-4  # rad/s, from a zero prior
    assert np.linalg.norm(filt.x.b_a - world.b_a) < 0.02  # m/s^2
    assert np.linalg.norm(out[-1]["dp"]) < 0.02


def test_pose_nees_over_monte_carlo_runs() -> None:
    """Noisy IMU (BMI055 densities) and 0.5 px features: the final pose NEES, summed over runs,
    is chi-square with 6 R degrees of freedom when the filter is consistent."""
    runs = 8
    nees = []
    for seed in range(runs):
        world = make_world(FLIGHT, 4.0, seed=seed, imu_noise=BMI055, pixel_sigma=0.5, n_points=800)
        _, out = run(world, VioParams(filter=FilterParams(feature_sigma_px=0.5)))
        o = out[-1]
        e = np.concatenate([o["dth"], o["dp"]])
        nees.append(float(e @ np.linalg.solve(o["P"], e)))
    lo, hi = chi2.ppf([0.005, 0.995], 6 * runs) / runs
    assert lo <= np.mean(nees) <= hi, (np.mean(nees), lo, hi)


def test_standing_still_uses_zero_velocity_updates() -> None:
    # KLT on still images returns nearly the same position every frame: 0.1 px of noise
    world = make_world(STILL, 3.0, imu_noise=BMI055, pixel_sigma=0.1)
    _, out = run(world, VioParams())
    zupt = [o["rep"].zupt for o in out]
    assert np.mean(zupt[2:]) > 0.9
    assert max(np.linalg.norm(o["v"]) for o in out) < 0.01
    assert np.linalg.norm(out[-1]["dp"]) < 0.005
    _, off = run(world, VioParams(filter=FilterParams(zupt=False)))
    assert not any(o["rep"].zupt for o in off)


def test_divergence_resets_and_reports(exact: World) -> None:
    params = VioParams()
    k0 = exact.index(exact.frames[0].stamp) - 1
    filt = Msckf(CALIB, params, initial_from_state(exact.state_at(k0), params))
    for fr in exact.frames[:5]:
        filt.propagate(exact.imu, fr.stamp)
        filt.step(fr, exact.imu)
    good = filt.x
    filt.x = dataclasses.replace(filt.x, v=np.array([80.0, 0.0, 0.0]))
    fr = exact.frames[5]
    filt.propagate(exact.imu, fr.stamp)
    rep = filt.step(fr, exact.imu)
    assert "speed" in rep.reset
    assert filt.clones == [] and filt.P.shape == (15, 15)
    assert np.allclose(filt.x.p, good.p)  # back at the last sane state
