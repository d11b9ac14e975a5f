"""What an evaluation rests on: errors where a metric is undefined, warnings where it is weak.

Errors (:class:`EvalInputError`; exit code 3 on the command line, naming the file at fault):

- a trajectory with a NaN or infinite value, a position beyond :data:`MAX_ABS_POSITION_M`,
  a stamp beyond :data:`MAX_ABS_STAMP_S` (not seconds), a zero quaternion, a rotation
  matrix that is not one (KITTI rows), or stamps that are all equal;
- an estimate or ground truth without stamps (KITTI without times) whose pose count differs
  from the other's: pairing by index would be a guess;
- fewer associated poses than the alignment needs
  (:data:`~mavtool.metrics.align.ALIGN_MIN_POSES`);
- a Sim(3) or scale alignment over a window where the estimate, or the ground truth, does
  not move: the scale is 0/0 (or 0).

Warnings (plain sentences kept on the result; the command prints them on stderr and in the
JSON ``warnings``):

- **alignment rotation poorly determined.** The rotation of the closed-form alignment is
  fixed by the spread of the window's positions across their main direction. Linearising
  ``p_ref = s R p_est + t + e`` about the solution with residuals e of standard deviation
  sigma per axis, the information on a small rotation is ``k (tr C - C) / sigma^2`` for the
  (scaled) centred covariance C of the k window positions; its weakest direction, the turn
  about the main axis of C, has the eigenvalue ``k (lambda_2 + lambda_3) / sigma^2``. So the
  rotation is uncertain by ``sigma / (sqrt(k) * lever)`` rad (1 sigma) with the lever
  ``sqrt(lambda_2 + lambda_3)``: the RMS distance of the window's positions from their main
  axis (for posyaw, the rotation about z: the RMS horizontal distance from the centroid).
  sigma is estimated from the residuals after the alignment (degrees of freedom removed).
  Warned above :data:`ALIGN_ROT_SIGMA_WARN_DEG`; a lever below :data:`STILL_M` (the window
  lies on a line or does not move) leaves the rotation undetermined. The issue's case, a
  log that hovers for most of the first 100 poses, gives tens of degrees. Residuals of real
  estimates are correlated in time, so the true misalignment is often 2-3 times the value.
- **alignment scale poorly determined** (sim3, scale): the same argument gives the relative
  uncertainty ``sigma / (s sqrt(k tr C_est))``; warned above :data:`ALIGN_SCALE_SIGMA_WARN`.
- **few RPE pairs**: fewer than :data:`RPE_MIN_PAIRS` pairs make the RPE statistics anecdotal.
- **scale error from near-zero path lengths**: sub-trajectories whose ground-truth path is
  shorter than :data:`SCALE_MIN_SEGMENT_FRACTION` of the average sub-trajectory (a hover)
  give ratios of noise; too few poses for K sub-trajectories give no scale error at all.
- **paired by index**: a trajectory without stamps against a stamped one of the same length.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.io.bounds import MAX_ABS_POSITION_M, MAX_ABS_STAMP_S
from mavtool.metrics.align import Alignment
from mavtool.metrics.scale import ScaleError
from mavtool.trajectory import Trajectory

Side = Literal["ref", "est"]

#: a rotation part with an entry of |R^T R - I| above this is not a rotation
ROTATION_ORTHONORMAL_TOL = 1e-2
#: a spread below this [m] is no motion at all
STILL_M = 1e-9
#: warn when the alignment's rotation is uncertain by more than this [deg] (1 sigma)
ALIGN_ROT_SIGMA_WARN_DEG = 1.0
#: warn when the alignment's scale is uncertain by more than this fraction (1 sigma)
ALIGN_SCALE_SIGMA_WARN = 0.05
#: warn when the RPE has fewer pairs than this
RPE_MIN_PAIRS = 10
#: a scale sub-trajectory whose ground-truth path is below this fraction of the average is near zero
SCALE_MIN_SEGMENT_FRACTION = 0.05

#: degrees of freedom each alignment removes from the residuals
_DOF = {"none": 0, "se3": 6, "sim3": 7, "scale": 1, "posyaw": 4}


class EvalInputError(ValueError):
    """The data cannot be evaluated. ``side`` names the trajectory at fault: 'ref' or 'est'.

    ``hint``: an optional remedy naming :class:`~mavtool.metrics.trajectory_eval.EvalParams`
    fields in braces (``"raise {max_diff}"``), as :class:`mavtool.errors.BadInput` takes it;
    ``str()`` spells each name as ``name=``.
    """

    def __init__(self, message: str, side: Side = "est", hint: str | None = None) -> None:
        self.problem = message
        self.hint = hint
        super().__init__(str(BadInput(None, message, hint=hint)))
        self.side: Side = side


class NotEnoughMatches(EvalInputError):
    """Association left too few pose pairs to evaluate."""


def check_poses(traj: Trajectory, side: Side) -> None:
    """EvalInputError unless ``traj`` holds finite, plausible poses (see the module docstring)."""
    n = len(traj)
    if n == 0:
        raise EvalInputError("no poses", side)
    finite = np.isfinite(traj.t) & np.isfinite(traj.p_W).all(axis=1) & np.isfinite(traj.q_W_X).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        raise EvalInputError(f"pose {i} (of {n}) has a NaN or infinite value", side)
    far = np.abs(traj.p_W).max(axis=1) > MAX_ABS_POSITION_M
    if far.any():
        i = int(np.argmax(far))
        raise EvalInputError(
            f"pose {i} (of {n}): position {np.abs(traj.p_W[i]).max():.3g} m from the origin, beyond"
            f" {MAX_ABS_POSITION_M:g} m: not a trajectory", side)
    if traj.stamped:
        late = np.abs(traj.t) > MAX_ABS_STAMP_S
        if late.any():
            i = int(np.argmax(late))
            raise EvalInputError(f"pose {i} (of {n}): stamp {traj.t[i]:.6g} is not a time in seconds"
                                 f" (beyond {MAX_ABS_STAMP_S:g} s)", side)
        if n > 1 and traj.t[-1] == traj.t[0]:
            raise EvalInputError(f"all {n} stamps are equal (t = {float(traj.t[0])!r} s): nothing to evaluate over time", side)
    zero_q = np.linalg.norm(traj.q_W_X, axis=1) < 1e-9
    if zero_q.any():
        raise EvalInputError(f"pose {int(np.argmax(zero_q))} (of {n}): zero quaternion", side)
    R = traj.R_W_X
    dev = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    bad = (dev > ROTATION_ORTHONORMAL_TOL) | (np.linalg.det(R) < 0)
    if bad.any():
        i = int(np.argmax(bad))
        raise EvalInputError(f"pose {i} (of {n}): the rotation part is not a rotation (|R^T R - I| = {dev[i]:.2g})", side)


def pair_unstamped(ref: Trajectory, est: Trajectory) -> tuple[Trajectory, list[str]]:
    """The estimate ready for :func:`~mavtool.metrics.associate.associate`, and warnings.

    A trajectory without stamps pairs by index, which holds only for trajectories of one
    length; an unstamped estimate of a stamped ground truth takes the ground truth's stamps.
    """
    if ref.stamped and est.stamped:
        return est, []
    if len(ref) != len(est):
        side: Side = "ref" if not ref.stamped and est.stamped else "est"
        both = "neither trajectory has" if not (ref.stamped or est.stamped) else (
            "the ground truth has no" if side == "ref" else "the estimate has no")
        raise EvalInputError(
            f"{both} stamps (KITTI without times), so poses pair by index, but the ground truth has {len(ref)}"
            f" poses and the estimate {len(est)}: give times to pair them by stamp", side)
    if ref.stamped and not est.stamped:
        est = Trajectory(ref.t.copy(), est.p_W, est.q_W_X, est.name, True, est.R_W_X)
        return est, [f"the estimate has no stamps (KITTI without times): paired with the ground truth by index ({len(est)} poses)"]
    if est.stamped and not ref.stamped:
        return est, [f"the ground truth has no stamps (KITTI without times): paired with the estimate by index ({len(est)} poses)"]
    return est, []


def spread(p: FloatArray) -> float:
    """RMS distance [m] of the (k, d) positions ``p`` from their centroid."""
    c = p - p.mean(axis=0)
    return float(np.sqrt(np.mean(np.sum(c * c, axis=1)))) if len(p) else 0.0


def check_window(p_est: FloatArray, p_ref: FloatArray, method: str) -> None:
    """EvalInputError when the scale of a sim3 / scale alignment over the window is undefined."""
    if method not in ("sim3", "scale"):
        return
    k = len(p_est)
    if spread(p_est) <= STILL_M:
        raise EvalInputError(f"the estimate does not move over the {k} poses of the alignment window:"
                             f" the {method} scale is undefined (0/0)", "est")
    if spread(p_ref) <= STILL_M:
        raise EvalInputError(f"the ground truth does not move over the {k} poses of the alignment window:"
                             f" the {method} scale would be 0", "ref")


@dataclass(frozen=True)
class AlignQuality:
    """How well the window determines an alignment (see the module docstring).

    ``lever_m``: RMS distance [m] of the scaled window positions from their main axis (posyaw:
    horizontal distance from the centroid); ``resid_m``: residual standard deviation per axis
    [m]; ``rot_sigma_deg``: 1-sigma uncertainty of the rotation about its weakest axis [deg]
    (inf when the lever is zero or the ground truth does not move, NaN for methods without a
    rotation); ``scale_sigma``: relative 1-sigma uncertainty of the scale (NaN without a scale);
    ``ref_still``: the ground truth does not move over the window.
    """

    n: int
    lever_m: float
    resid_m: float
    rot_sigma_deg: float
    scale_sigma: float
    ref_still: bool = False


def alignment_quality(p_est: FloatArray, p_ref: FloatArray, al: Alignment) -> AlignQuality:
    """The :class:`AlignQuality` of ``al`` over its window (the first ``al.n`` associated positions)."""
    k = al.n
    nan = float("nan")
    if al.method == "none" or k < 2:
        return AlignQuality(k, nan, nan, nan, nan)
    x, y = p_est[:k], p_ref[:k]
    r = y - (al.s * x @ al.R.T + al.t)
    dof = _DOF.get(al.method, 6)
    sigma = float(np.sqrt(np.sum(r * r) / max(3 * k - dof, 1)))
    xc = x - x.mean(axis=0)
    if al.method == "posyaw":
        lever = float(np.sqrt(np.mean(xc[:, 0] ** 2 + xc[:, 1] ** 2)))
    elif al.method == "scale":
        lever = nan
    else:
        lam = np.sort(np.linalg.eigvalsh(xc.T @ xc / k))[::-1] * al.s**2
        lever = float(np.sqrt(max(lam[1] + lam[2], 0.0)))
    ref_still = spread(y[:, :2] if al.method == "posyaw" else y) <= STILL_M
    if al.method == "scale":
        rot = nan
    elif lever <= STILL_M or ref_still:
        rot = float("inf")
    else:
        rot = float(np.degrees(sigma / (np.sqrt(k) * lever)))
    scale_sigma = nan
    if al.method in ("sim3", "scale"):
        total = float(np.sqrt(np.sum(xc * xc)))
        scale_sigma = sigma / (al.s * total) if total > 0 and al.s > 0 else float("inf")
    return AlignQuality(k, lever, sigma, rot, scale_sigma, ref_still)


def alignment_warnings(q: AlignQuality, method: str, n_matched: int) -> list[str]:
    """Warnings of an :class:`AlignQuality` of a window out of ``n_matched`` poses: rotation or scale poorly determined."""
    out: list[str] = []
    what = "the rotation about z" if method == "posyaw" else "the rotation"
    hint = ("align over more poses with motion ({n_align})" if q.n < n_matched
            else "the window holds all matched poses: the trajectory has too little motion for it")
    if q.rot_sigma_deg == float("inf"):
        motion = "move horizontally" if method == "posyaw" else "move off one line"
        who = (f"the ground truth does not move over the {q.n} poses of the alignment window" if q.ref_still
               else f"the {q.n} poses of the alignment window do not {motion}")
        out.append(f"alignment: {who}, so {what} is not determined; {hint}")
    elif q.rot_sigma_deg > ALIGN_ROT_SIGMA_WARN_DEG:
        size = "over 90" if q.rot_sigma_deg > 90 else f"{q.rot_sigma_deg:.2g}"
        across = "horizontally" if method == "posyaw" else "across their main direction"
        out.append(
            f"alignment poorly determined: the {q.n} poses of the alignment window spread {q.lever_m:.3g} m {across}"
            f" against a residual of {q.resid_m:.3g} m, so {what} is uncertain by {size} deg (1 sigma, warned above"
            f" {ALIGN_ROT_SIGMA_WARN_DEG:g}); {hint}")
    if q.scale_sigma > ALIGN_SCALE_SIGMA_WARN:
        size = "over 100" if q.scale_sigma > 1 else f"{100 * q.scale_sigma:.2g}"
        out.append(f"alignment scale poorly determined: uncertain by {size} % (1 sigma, warned above"
                   f" {100 * ALIGN_SCALE_SIGMA_WARN:g} %) over the {q.n} poses of the alignment window; {hint}")
    return out


def rpe_warnings(n_pairs: int, delta: float, unit: str) -> list[str]:
    """A warning when the RPE rests on fewer than :data:`RPE_MIN_PAIRS` pairs."""
    if n_pairs >= RPE_MIN_PAIRS:
        return []
    return [f"RPE over {delta:g} {unit} from only {n_pairs} pair{'s' if n_pairs != 1 else ''} (fewer than {RPE_MIN_PAIRS}):"
            " weak statistics; a shorter {rpe_delta} or {all_pairs} gives more"]


def scale_warnings(se: ScaleError, n_matched: int) -> list[str]:
    """Warnings on a scale error over ``n_matched`` associated poses: too few poses, near-zero paths."""
    k = se.k
    if n_matched < k + 1:
        return [f"no scale error: K = {k} sub-trajectories need at least {k + 1} matched poses, {n_matched} matched ({{scale_k}})"]
    d_ref = se.ref_lengths
    total = float(d_ref.sum())
    if total <= STILL_M:
        return ["no scale error: the ground truth does not move"]
    short = d_ref < SCALE_MIN_SEGMENT_FRACTION * total / k
    if not short.any():
        return []
    undefined = int(np.count_nonzero(~np.isfinite(se.ratios)))
    left = f"; {undefined} without ground-truth motion left out" if undefined else ""
    return [f"scale error: {int(short.sum())} of {k} sub-trajectories move less than {SCALE_MIN_SEGMENT_FRACTION:g} of the"
            f" average on the ground truth (shortest {d_ref.min():.3g} m of {total / k:.3g} m): their length ratios"
            f" are noise{left}"]
