"""Metrics against closed forms on synthetic trajectories (no reference data needed)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mavtool.geometry import matrix_to_quat_wxyz, yaw_matrix
from mavtool.metrics.align import align
from mavtool.metrics.associate import associate, nearest_indices
from mavtool.metrics.error_stats import summarize
from mavtool.metrics.rpe import pairs
from mavtool.metrics.scale import scale_error
from mavtool.metrics.trajectory_eval import EvalParams, evaluate
from mavtool.trajectory import Trajectory


def wavy(n: int = 400, rate: float = 20.0, seed: int = 0) -> Trajectory:
    """A smooth 3-D path with changing orientation."""
    t = 1000.0 + np.arange(n) / rate
    s = t - t[0]
    p = np.column_stack([2 * np.sin(0.3 * s), 1.5 * np.cos(0.2 * s) + 0.1 * s, 1 + 0.3 * np.sin(0.5 * s)])
    rv = np.column_stack([0.2 * np.sin(0.4 * s), 0.1 * np.cos(0.3 * s), 0.25 * s])
    R = Rotation.from_rotvec(rv).as_matrix()
    return Trajectory(t, p, matrix_to_quat_wxyz(R), "gt")


def similarity(traj: Trajectory, R: np.ndarray, t: np.ndarray, s: float) -> Trajectory:
    return traj.transformed(R, t, s).with_name("est")


R0 = Rotation.from_rotvec([0.3, -0.8, 1.9]).as_matrix()
T0 = np.array([4.0, -2.0, 0.5])


@pytest.mark.parametrize("n_align", [None, 100, 20])
def test_se3_alignment_recovers_rigid_transform_exactly(n_align: int | None) -> None:
    gt = wavy()
    est = similarity(gt, R0.T, -R0.T @ T0, 1.0)  # est = T^-1 gt, so aligning est gives gt back
    res = evaluate(gt, est, EvalParams(align="se3", n_align=n_align))
    np.testing.assert_allclose(res.alignment.R, R0, atol=1e-12)
    np.testing.assert_allclose(res.alignment.t, T0, atol=1e-12)
    assert res.matched == len(gt)
    assert summarize(res.ate.trans).max < 1e-12
    assert summarize(res.ate.rot_deg).max < 1e-9
    assert summarize(res.rpe.trans).max < 1e-12


def test_sim3_alignment_recovers_scale() -> None:
    gt = wavy()
    s = 0.37
    est = similarity(gt, R0, T0, s)
    al = align(est.p_W, gt.p_W, "sim3", None)
    assert al.s == pytest.approx(1 / s, rel=1e-12)
    np.testing.assert_allclose(al.R, R0.T, atol=1e-12)
    res = evaluate(gt, est, EvalParams(align="sim3", n_align=None))
    assert summarize(res.ate.trans).max < 1e-11
    # SE(3) alignment cannot fix the scale: the scale error sees it, all sub-trajectories alike
    res_se3 = evaluate(gt, est, EvalParams(align="se3", n_align=None))
    np.testing.assert_allclose(res_se3.scale.ratios, s, rtol=1e-12)
    assert res_se3.scale.mean == pytest.approx(1 - s, rel=1e-12)
    assert res_se3.scale.variance == pytest.approx(0.0, abs=1e-20)


def test_scale_only_and_posyaw() -> None:
    gt = wavy()
    est = similarity(gt, np.eye(3), np.zeros(3), 2.0)
    al = align(est.p_W, gt.p_W, "scale", None)
    assert al.s == pytest.approx(0.5, rel=1e-12)
    np.testing.assert_allclose(al.R, np.eye(3))
    Rz = yaw_matrix(1.1)
    est = similarity(gt, Rz, np.array([1.0, 2.0, 3.0]), 1.0)
    al = align(est.p_W, gt.p_W, "posyaw", None)
    np.testing.assert_allclose(al.R, Rz.T, atol=1e-12)
    np.testing.assert_allclose(al.R @ np.array([1.0, 2.0, 3.0]) + al.t, 0, atol=1e-12)
    # a roll error is not removed by posyaw: the alignment stays a pure yaw, errors remain
    est = similarity(gt, Rotation.from_rotvec([0.1, 0, 0]).as_matrix(), np.zeros(3), 1.0)
    res = evaluate(gt, est, EvalParams(align="posyaw", n_align=None))
    assert res.alignment.R[2, 2] == 1.0 and res.alignment.R[0, 2] == 0.0
    assert summarize(res.ate.rot_deg).min > 5.0


def test_constant_drift_gives_known_rpe_and_ate() -> None:
    gt = wavy(n=401, rate=20.0)
    c = np.array([0.03, -0.04, 0.0])  # drift velocity, 5 cm/s in the world
    est = Trajectory(gt.t, gt.p_W + (gt.t - gt.t[0])[:, None] * c, gt.q_W_X, "est")
    res = evaluate(gt, est, EvalParams(align="none", rpe_delta=0.5, rpe_unit="s"))
    # pairs every 10 poses (0.5 s at 20 Hz): 40 non-overlapping pairs, each off by |c| 0.5 s
    assert res.rpe.trans.size == 40
    np.testing.assert_allclose(res.rpe.trans, 0.05 * 0.5, rtol=1e-9)
    np.testing.assert_allclose(res.rpe.rot_deg, 0.0, atol=1e-6)
    np.testing.assert_allclose(res.ate.trans, 0.05 * (gt.t - gt.t[0]), atol=1e-12)
    st = summarize(res.ate.trans)
    span = 0.05 * (gt.t[-1] - gt.t[0])
    assert st.mean == pytest.approx(span / 2, rel=1e-12)
    assert st.rmse == pytest.approx(np.sqrt(np.mean((0.05 * (gt.t - gt.t[0])) ** 2)), rel=1e-12)
    assert st.max == pytest.approx(span, rel=1e-12)
    # all pairs: one per pose that has a partner 0.5 s later
    res_all = evaluate(gt, est, EvalParams(align="none", rpe_delta=0.5, rpe_unit="s", all_pairs=True))
    assert res_all.rpe.trans.size == 401 - 10
    np.testing.assert_allclose(res_all.rpe.trans, 0.025, rtol=1e-9)


def test_rotational_drift_rpe() -> None:
    gt = wavy(n=201, rate=10.0)
    yaw_only = yaw_matrix(0.3 * (gt.t - gt.t[0]))  # yaw rotations commute with a yaw drift
    gt = Trajectory(gt.t, gt.p_W, matrix_to_quat_wxyz(yaw_only), "gt")
    w = 0.02  # rad/s yaw drift applied in the body frame
    R_drift = Rotation.from_rotvec((gt.t - gt.t[0])[:, None] * np.array([[0, 0, w]])).as_matrix()
    R_est = gt.R_W_X @ R_drift
    est = Trajectory(gt.t, gt.p_W, matrix_to_quat_wxyz(R_est), "est")
    res = evaluate(gt, est, EvalParams(align="none", rpe_delta=1.0, rpe_unit="s"))
    np.testing.assert_allclose(res.rpe.rot_deg, np.degrees(w * 1.0), rtol=1e-7)


def test_frame_and_metre_pairs() -> None:
    gt = wavy(n=23)
    i, j = pairs(gt, 5, "f")
    np.testing.assert_array_equal(i, [0, 5, 10, 15])
    np.testing.assert_array_equal(j, [5, 10, 15, 20])
    i, j = pairs(gt, 5, "f", all_pairs=True)
    assert len(i) == 18 and (j - i == 5).all()
    line = Trajectory(np.arange(11.0), np.column_stack([np.arange(11.0) * 0.5, np.zeros(11), np.zeros(11)]), np.tile([1.0, 0, 0, 0], (11, 1)))
    i, j = pairs(line, 1.0, "m")  # 0.5 m per pose: every second pose
    np.testing.assert_array_equal(i, [0, 2, 4, 6, 8])
    np.testing.assert_array_equal(j, [2, 4, 6, 8, 10])
    with pytest.raises(ValueError):
        pairs(line, 1.5, "f")


def test_nearest_association_rule() -> None:
    long_t = np.array([0.0, 0.1, 0.1, 0.2, 0.3])
    short_t = np.array([0.049, 0.051, 0.15, 0.25, 0.4])
    i_s, i_l = nearest_indices(short_t, long_t, 0.06)
    # 0.049 -> 0.0; 0.051 -> first of the repeated 0.1; 0.15 tie -> earlier (first 0.1); 0.25 tie -> 0.2; 0.4 unmatched
    np.testing.assert_array_equal(i_s, [0, 1, 2, 3])
    np.testing.assert_array_equal(i_l, [0, 1, 1, 3])


def test_association_uses_shorter_trajectory_and_offset() -> None:
    gt = wavy(n=400, rate=100.0)
    est = gt.take(np.arange(0, 400, 7))
    shifted = Trajectory(est.t - 0.255, est.p_W, est.q_W_X, "est")  # half-way between gt stamps
    a = associate(gt, shifted, max_diff=0.001, t_offset=0.255)
    assert len(a.est) == len(est)
    np.testing.assert_allclose(a.ref.p_W, est.p_W)
    a0 = associate(gt, shifted, max_diff=0.001)
    assert len(a0.est) == 0
    # the estimate is longer: each ground-truth stamp looks for its nearest estimate
    a = associate(est, gt, max_diff=0.004)
    assert len(a.est) == len(est)


def test_interpolated_association_is_exact_on_linear_motion() -> None:
    t = np.arange(0, 10, 0.01)
    p = np.column_stack([t, 2 * t, np.zeros_like(t)])
    yaw = 0.1 * t
    gt = Trajectory(t, p, matrix_to_quat_wxyz(yaw_matrix(yaw)))
    te = np.arange(0.003, 9.99, 0.0333)
    est = Trajectory(te, np.column_stack([te, 2 * te, np.zeros_like(te)]), matrix_to_quat_wxyz(yaw_matrix(0.1 * te)))
    res = evaluate(gt, est, EvalParams(sync="interpolate", align="none"))
    assert res.matched == len(te)
    assert summarize(res.ate.trans).max < 1e-12
    assert summarize(res.ate.rot_deg).max < 1e-6


def test_scale_error_closed_form_per_segment() -> None:
    x = np.linspace(0, 10, 101)
    p_ref = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    stretch = np.where(x[:-1] < 5, 1.2, 0.9)  # first half 20 % long, second half 10 % short
    p_est = np.column_stack([np.concatenate([[0.0], np.cumsum(np.diff(x) * stretch)]), np.zeros_like(x), np.zeros_like(x)])
    se = scale_error(p_ref, p_est, k=2)
    np.testing.assert_allclose(se.ratios, [1.2, 0.9], rtol=1e-12)
    assert se.mean == pytest.approx(0.15, rel=1e-12)
    assert se.variance == pytest.approx(0.0025, rel=1e-9)


def test_stats() -> None:
    st = summarize(np.array([3.0, 4.0]))
    assert (st.rmse, st.mean, st.median, st.std, st.min, st.max, st.n) == (pytest.approx(np.sqrt(12.5)), 3.5, 3.5, 0.5, 3.0, 4.0, 2)
    assert summarize(np.array([])).n == 0
