"""Issue 14 at the library level: EvalParams validation, degenerate data, and the warnings on weak results.

Known answers: the alignment conditioning on a circle with a residual pattern the alignment
cannot absorb (closed form in mavtool.metrics.checks), pair counts and sub-trajectory lengths
counted by hand.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mavtool.errors import BadInput, ParamError
from mavtool.geometry import matrix_to_quat_wxyz
from mavtool.io.extrinsics import read_transform
from mavtool.metrics.align import align
from mavtool.metrics.checks import (
    ALIGN_ROT_SIGMA_WARN_DEG,
    RPE_MIN_PAIRS,
    EvalInputError,
    alignment_quality,
    alignment_warnings,
    check_poses,
    pair_unstamped,
)
from mavtool.metrics.scale import scale_error
from mavtool.metrics.trajectory_eval import EvalParams, evaluate
from mavtool.trajectory import Trajectory
from tests.metrics.test_metrics import wavy


def traj(p: np.ndarray, t: np.ndarray | None = None, stamped: bool = True) -> Trajectory:
    n = len(p)
    t = 100.0 + 0.05 * np.arange(n) if t is None else t
    return Trajectory(np.asarray(t, float), np.asarray(p, float), np.tile([1.0, 0, 0, 0], (n, 1)), "x", stamped)


# -- EvalParams ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("max_diff", float("nan")), ("max_diff", -0.01), ("max_diff", float("inf")), ("max_diff", "0.01"),
        ("t_offset", float("nan")), ("t_offset", float("-inf")), ("t_offset", None),
        ("n_align", 1), ("n_align", 0), ("n_align", -5), ("n_align", 2.5), ("n_align", "all"), ("n_align", True),
        ("rpe_delta", 0.0), ("rpe_delta", -0.5), ("rpe_delta", float("nan")), ("rpe_delta", float("inf")),
        ("scale_k", 0), ("scale_k", 1.5), ("scale_k", "10"),
        ("align", "bogus"), ("sync", "linear"), ("rpe_unit", "ms"), ("all_pairs", 1),
    ],
)
def test_eval_params_reject_bad_values(key: str, value: Any) -> None:
    with pytest.raises(ParamError) as exc:
        EvalParams(**{key: value})
    assert exc.value.key == key


@pytest.mark.parametrize(("align_", "need"), [("se3", 3), ("sim3", 3), ("posyaw", 2), ("scale", 2)])
def test_n_align_at_least_what_the_method_needs(align_: str, need: int) -> None:
    assert EvalParams(align=align_, n_align=need).n_align == need  # type: ignore[arg-type]
    if need > 2:
        with pytest.raises(ParamError, match=f"needs at least {need}") as exc:
            EvalParams(align=align_, n_align=need - 1)  # type: ignore[arg-type]
        assert exc.value.key == "n_align"
    assert EvalParams(align=align_, n_align=None).n_align is None  # type: ignore[arg-type]


def test_frames_need_a_whole_delta() -> None:
    assert EvalParams(rpe_unit="f", rpe_delta=3).rpe_delta == 3.0
    with pytest.raises(ParamError) as exc:
        EvalParams(rpe_unit="f", rpe_delta=0.5)
    assert exc.value.key == "rpe_delta"
    with pytest.raises(ParamError):  # dataclasses.replace validates too
        replace(EvalParams(), rpe_unit="f")


def test_eval_params_from_yaml(tmp_path: Path) -> None:
    cfg = tmp_path / "p.yaml"
    cfg.write_text("align: bogus\n")
    with pytest.raises(ParamError) as exc:
        EvalParams.from_yaml(cfg)
    assert exc.value.key == "align" and exc.value.source == str(cfg)
    cfg.write_text("n_align: all\nrpe_unit: f\n")
    p = EvalParams.from_yaml(cfg)
    assert p.n_align is None and p.rpe_unit == "f" and p.rpe_delta == 1.0  # f alone: one frame
    cfg.write_text("n_align: two\n")
    with pytest.raises(ParamError, match="whole number"):
        EvalParams.from_yaml(cfg)
    cfg.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(BadInput, match="UTF-8"):
        EvalParams.from_yaml(cfg)


# -- degenerate data ------------------------------------------------------------------------
def test_check_poses_rejects_absurd_values() -> None:
    good = wavy(n=50)
    check_poses(good, "est")
    p = good.p_W.copy()
    p[7, 1] = 1e300
    with pytest.raises(EvalInputError, match=r"pose 7.*1e\+300"):
        check_poses(replace(good, p_W=p), "est")
    p[7, 1] = np.nan
    with pytest.raises(EvalInputError, match=r"pose 7.*NaN"):
        check_poses(replace(good, p_W=p), "ref")
    with pytest.raises(EvalInputError, match="not a time in seconds"):
        check_poses(replace(good, t=good.t * 1e9), "est")  # nanoseconds in a TUM file
    with pytest.raises(EvalInputError, match="stamps are equal") as exc:
        check_poses(replace(good, t=np.full(50, 3.0)), "ref")
    assert exc.value.side == "ref"
    q = good.q_W_X.copy()
    q[3] = 0.0
    with pytest.raises(EvalInputError, match=r"pose 3.*zero quaternion"):
        check_poses(replace(good, q_W_X=q, _R=None), "est")
    T = good.T_W_X.copy()
    T[4, :3, :3] *= 2.0  # a KITTI row whose rotation part is scaled
    with pytest.raises(EvalInputError, match=r"pose 4.*not a rotation"):
        check_poses(Trajectory.from_matrices(good.t, T, stamped=False), "est")


def test_too_few_poses_name_the_trajectory_at_fault() -> None:
    gt = wavy(n=100)
    with pytest.raises(EvalInputError, match=r"the estimate has only 2 poses.*at least 3") as exc:
        evaluate(gt, gt.take(np.arange(2)))
    assert exc.value.side == "est"
    with pytest.raises(EvalInputError, match="the ground truth has only 2 poses") as exc:
        evaluate(gt.take(np.arange(2)), gt)
    assert exc.value.side == "ref"
    # posyaw needs two
    res = evaluate(gt, gt.take(np.arange(2)), EvalParams(align="posyaw", scale_k=1))
    assert res.matched == 2


def test_pairing_by_index_needs_equal_counts() -> None:
    gt = wavy(n=100)
    kitti = replace(gt, t=np.arange(100.0), stamped=False)
    with pytest.raises(EvalInputError, match="100 poses and the estimate 80") as exc:
        pair_unstamped(gt, kitti.take(np.arange(80)))
    assert exc.value.side == "est"
    with pytest.raises(EvalInputError, match="ground truth has no stamps") as exc:
        pair_unstamped(kitti, gt.take(np.arange(80)))
    assert exc.value.side == "ref"
    est, notes = pair_unstamped(gt, kitti)
    assert est.stamped and np.array_equal(est.t, gt.t) and "by index" in notes[0]
    res = evaluate(gt, kitti)
    assert res.matched == 100 and any("by index" in w for w in res.warnings)
    both, notes = pair_unstamped(kitti, kitti)  # the normal KITTI case: no word
    assert notes == [] and not both.stamped


def test_stationary_window_under_sim3_is_an_error_and_under_se3_a_warning() -> None:
    gt = wavy(n=200)
    still = traj(np.ones((200, 3)), gt.t)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy warning may leak
        with pytest.raises(EvalInputError, match=r"estimate does not move.*sim3 scale is undefined") as exc:
            evaluate(gt, still, EvalParams(align="sim3"))
        assert exc.value.side == "est"
        with pytest.raises(EvalInputError, match="ground truth does not move") as exc:
            evaluate(replace(still, name="gt"), gt, EvalParams(align="scale"))
        assert exc.value.side == "ref"
        res = evaluate(gt, still, EvalParams(align="se3"))
        assert any("rotation is not determined" in w for w in res.warnings)
        res = evaluate(still, gt, EvalParams(align="se3"))
        assert any("ground truth does not move" in w for w in res.warnings)
        assert any("no scale error: the ground truth does not move" in w for w in res.warnings)
        assert np.isnan(res.scale.mean)


# -- warnings on weak results ------------------------------------------------------------
def circle(n: int, r: float, e: float) -> tuple[np.ndarray, np.ndarray]:
    """n points on a circle of radius r (est) and the same with z residuals +-e (ref).

    For even n the pattern (-1)^i is orthogonal to every small rigid motion's effect on the
    circle (constant, cos and sin of the angle), so the best alignment is the identity and
    the residuals stay +-e."""
    a = 2 * np.pi * np.arange(n) / n
    x = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(n)])
    y = x + np.column_stack([np.zeros(n), np.zeros(n), e * (-1.0) ** np.arange(n)])
    return x, y


@pytest.mark.parametrize(("method", "dof"), [("se3", 6), ("sim3", 7)])
def test_alignment_quality_closed_form(method: str, dof: int) -> None:
    n, r, e = 12, 1.0, 0.01
    x, y = circle(n, r, e)
    al = align(x, y, method, None)  # type: ignore[arg-type]
    np.testing.assert_allclose(al.R, np.eye(3), atol=1e-12)
    q = alignment_quality(x, y, al)
    sigma = np.sqrt(n * e**2 / (3 * n - dof))
    lever = r / np.sqrt(2)  # RMS distance from the main axis of a circle in its plane (lambda2 + lambda3 = r^2 / 2)
    assert q.resid_m == pytest.approx(sigma, rel=1e-9)
    assert q.lever_m == pytest.approx(lever, rel=1e-9)
    assert q.rot_sigma_deg == pytest.approx(np.degrees(sigma / (np.sqrt(n) * lever)), rel=1e-9)
    assert alignment_warnings(q, method, n) == []  # 0.15 deg
    if method == "sim3":
        assert q.scale_sigma == pytest.approx(sigma / np.sqrt(n * r**2), rel=1e-9)
    # ten times the residual: 1.5 deg, above the threshold
    x, y = circle(n, r, 10 * e)
    q = alignment_quality(x, y, align(x, y, method, None))  # type: ignore[arg-type]
    assert q.rot_sigma_deg > ALIGN_ROT_SIGMA_WARN_DEG
    (w,) = [w for w in alignment_warnings(q, method, n) if "rotation" in w]
    assert "window holds all matched poses" in w  # no {n_align} hint when the window is everything


def test_alignment_on_a_line_is_not_determined() -> None:
    p = np.column_stack([np.linspace(0, 5, 50), np.zeros(50), np.zeros(50)])
    al = align(p, p, "se3", None)
    q = alignment_quality(p, p, al)
    assert q.rot_sigma_deg == float("inf")
    (w,) = alignment_warnings(q, "se3", 80)
    assert "do not move off one line" in w and "{n_align}" in w


def hover_start(hover_s: float, seed: int) -> tuple[Trajectory, Trajectory]:
    """The issue's case: 100 Hz mocap-like poses (0.5 mm noise) that hover for ``hover_s`` seconds,
    against the same motion 50 ms late."""
    rng = np.random.default_rng(seed)
    t = 100.0 + np.arange(0.0, 20.0, 0.01)

    def path(s: np.ndarray) -> np.ndarray:
        s = np.clip(s - hover_s, 0.0, None)
        return np.column_stack([2 * np.sin(0.6 * s), 1.5 * (1 - np.cos(0.4 * s)) + 0.3 * s, 1 + 0.3 * np.sin(0.9 * s)])

    q = matrix_to_quat_wxyz(Rotation.from_rotvec(np.outer(t - 100.0, [0.0, 0.0, 0.1])).as_matrix())
    gt = Trajectory(t, path(t - 100.0) + rng.normal(0, 5e-4, (len(t), 3)), q, "gt")
    est = Trajectory(t, path(t - 100.05) + rng.normal(0, 5e-4, (len(t), 3)), q, "est")
    return gt, est


def test_hover_start_warns_and_aligning_over_all_poses_does_not() -> None:
    gt, est = hover_start(0.8, seed=1)
    res = evaluate(gt, est)  # se3 over the first 100 poses: 0.8 s of hover, 0.2 s of motion
    angle = np.degrees(Rotation.from_matrix(res.alignment.R).magnitude())
    assert angle > 5.0  # the misalignment the issue saw
    (w,) = res.warnings
    assert "alignment poorly determined" in w and "{n_align}" in w
    res = evaluate(gt, est, EvalParams(n_align=None))
    assert res.warnings == ()
    assert np.degrees(Rotation.from_matrix(res.alignment.R).magnitude()) < 0.2


def test_well_excited_trajectory_gives_no_warning() -> None:
    gt = wavy(n=400, rate=20.0)
    rng = np.random.default_rng(3)
    R = Rotation.from_rotvec([0.2, -0.1, 1.0]).as_matrix()
    est = gt.transformed(R, np.array([1.0, 2.0, 0.5]))
    est = replace(est, p_W=est.p_W + rng.normal(0, 0.005, est.p_W.shape))
    for method in ("se3", "sim3", "posyaw"):
        res = evaluate(gt, est, EvalParams(align=method))  # type: ignore[arg-type]
        assert res.warnings == (), method


def test_few_rpe_pairs_warn() -> None:
    gt = wavy(n=60, rate=20.0)  # 2.95 s: pairs (0, 10), (10, 20), ..., (40, 50): 5 of 0.5 s
    res = evaluate(gt, gt, EvalParams(rpe_delta=0.5))
    assert res.rpe.trans.size == 5
    (w,) = res.warnings
    assert f"only 5 pairs (fewer than {RPE_MIN_PAIRS})" in w
    gt = wavy(n=220, rate=20.0)  # 10.95 s: 21 pairs
    assert evaluate(gt, gt, EvalParams(rpe_delta=0.5)).warnings == ()


def test_scale_error_from_near_zero_path_warns() -> None:
    gt = wavy(n=101, rate=20.0)  # K = 10 sub-trajectories of 10 steps each: boundaries 0, 10, ..., 100
    p = gt.p_W.copy()
    p[21:31] = p[20]  # sub-trajectory 3 (poses 20..30) hovers exactly
    p[31:] -= p[31] - p[20]
    hover = replace(gt, p_W=p)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        se = scale_error(hover.p_W, hover.p_W, 10)
        assert np.isnan(se.ratios[2]) and np.isfinite(np.delete(se.ratios, 2)).all()
        assert se.mean == pytest.approx(0.0, abs=1e-12)
        res = evaluate(hover, hover, EvalParams(align="none"))
    (w,) = [w for w in res.warnings if w.startswith("scale error")]
    assert "1 of 10 sub-trajectories" in w and "1 without ground-truth motion left out" in w
    p2 = gt.p_W.copy()
    p2[21:31] = p[20] + 1e-4 * (gt.p_W[21:31] - gt.p_W[20])  # near zero, not zero
    p2[31:] -= p2[31] - (p[20] + 1e-4 * (gt.p_W[31] - gt.p_W[20]))
    res = evaluate(replace(gt, p_W=p2), replace(gt, p_W=p2), EvalParams(align="none"))
    (w,) = [w for w in res.warnings if w.startswith("scale error")]
    assert "1 of 10 sub-trajectories" in w and "left out" not in w
    short = evaluate(gt.take(np.arange(8)), gt.take(np.arange(8)), EvalParams(align="none", rpe_delta=0.1))
    assert any("need at least 11 matched poses, 8 matched" in w for w in short.warnings)


# -- transform files ---------------------------------------------------------------------
@pytest.mark.parametrize(
    ("content", "match"),
    [
        (bytes(range(256)), "not a UTF-8 text file"),
        ("T_M_C: caf\xe9\n".encode("latin-1"), "not a UTF-8 text file"),
        (b"[[NaN, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]", "NaN or infinite"),
        (json.dumps(np.diag([2.0, 1, 1, 1]).tolist()).encode(), "not a rigid transform"),
        (json.dumps(np.diag([-1.0, 1, 1, 1]).tolist()).encode(), "not a rigid transform"),
        (("[[" + "1" * 400 + ", 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]").encode(), "not a 4x4 matrix"),
        (b"[" * 100_000 + b"]" * 100_000, "nested too deeply|4x4"),
        (b"42\n", "not a 4x4 matrix"),
        (b"T_M_C: hello\n", "not a 4x4 matrix"),
        (b"{: [\n", "neither JSON nor YAML"),
        (b"[[1, 0], [0, 1]]", "4x4"),
    ],
)
def test_transform_files_fail_with_one_line(tmp_path: Path, content: bytes, match: str) -> None:
    f = tmp_path / "T.yaml"
    f.write_bytes(content)
    with pytest.raises(BadInput, match=match) as exc:
        read_transform(f)
    assert str(f) in str(exc.value) and "\n" not in str(exc.value)


def test_transform_file_missing_or_folder(tmp_path: Path) -> None:
    with pytest.raises(BadInput, match="no such transform file"):
        read_transform(tmp_path / "none.json")
    with pytest.raises(BadInput, match="is a folder"):
        read_transform(tmp_path)
