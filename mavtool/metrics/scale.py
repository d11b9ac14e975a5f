"""Scale error (thesis Eq. 4-4).

The associated trajectories are cut into K consecutive sub-trajectories of (nearly) equal
pose counts, sharing their boundary poses so that the pieces add up to the whole path.
For each, s_i = path length of the (aligned) estimate / path length of the ground truth.
Reported: the mean of |s_i - 1| and the (population) variance of |s_i - 1|, as Table 4-1
gives them, and the ratios themselves. A sub-trajectory without ground-truth motion has no
ratio (NaN) and is left out of the mean and variance; with none left, both are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mavtool.geometry import FloatArray


@dataclass(frozen=True)
class ScaleError:
    """``ratios`` s_i of the ``k`` sub-trajectories, ``ref_lengths`` their ground-truth path lengths [m]
    (both empty when there are fewer than k + 1 poses)."""

    k: int
    mean: float
    variance: float
    ratios: FloatArray
    ref_lengths: FloatArray = field(default_factory=lambda: np.zeros(0))

    def to_dict(self) -> dict[str, object]:
        return {"k": self.k, "mean": self.mean, "variance": self.variance, "ratios": self.ratios.tolist()}


def scale_error(p_ref: FloatArray, p_est: FloatArray, k: int = 10) -> ScaleError:
    """Scale error of associated (n, 3) positions over ``k`` sub-trajectories."""
    n = len(p_ref)
    if k < 1:
        raise ValueError("k must be >= 1")
    if n < k + 1:
        nan = float("nan")
        return ScaleError(k, nan, nan, np.full(0, nan), np.zeros(0))
    seg_ref = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p_ref, axis=0), axis=1))])
    seg_est = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p_est, axis=0), axis=1))])
    b = np.rint(np.linspace(0, n - 1, k + 1)).astype(int)
    d_ref = np.diff(seg_ref[b])
    d_est = np.diff(seg_est[b])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(d_ref > 0, d_est / d_ref, np.nan)
    err = np.abs(ratios - 1.0)
    if not np.isfinite(err).any():  # no sub-trajectory moves: nanmean would warn
        return ScaleError(k, float("nan"), float("nan"), ratios, d_ref)
    return ScaleError(k, float(np.nanmean(err)), float(np.nanvar(err)), ratios, d_ref)
