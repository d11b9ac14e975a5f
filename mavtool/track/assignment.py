"""Global data association: gated Gaussian likelihood + Hungarian assignment (docs/methods.md §5).

The thesis associates a detection with a prediction when the Gaussian likelihood
p_G(x_m | x_pred, P_pred) exceeds a threshold. Its negative logarithm is
(d^2 + log|S| + k log 2 pi) / 2 with d^2 the Mahalanobis distance of the innovation
and S its covariance; the threshold is applied as a chi-square gate on d^2 (the
better-conditioned equivalent) and the pairs are chosen by one global assignment that
minimises the summed negative log-likelihoods (scipy's Hungarian solver), instead of
taking the first match.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from mavtool.geometry import FloatArray


@lru_cache(maxsize=64)
def gate_threshold(prob: float, dof: int = 6) -> float:
    """Mahalanobis-squared gate keeping ``prob`` of true associations (chi-square);
    cached (``chi2.ppf`` costs ~0.1 ms and the tracker asks every frame)."""
    return float(chi2.ppf(prob, dof))


def assign(d2: FloatArray, log_det_S: FloatArray, gate: float) -> NDArray[np.int64]:
    """Optimal one-to-one pairs (track, detection) among gated pairs.

    Args:
        d2: (nt, nd) Mahalanobis distances squared.
        log_det_S: (nt, nd) log determinants of the innovation covariances.
        gate: pairs with d2 > gate are never associated.
    Returns:
        (m, 2) int array of (track index, detection index).
    """
    nt, nd = d2.shape
    if nt == 0 or nd == 0:
        return np.zeros((0, 2), dtype=np.int64)
    ok = d2 <= gate
    only = unique_pairs(ok)
    if only is not None:
        return _pairs(*only)
    if not ok.any():
        return np.zeros((0, 2), dtype=np.int64)
    nll = 0.5 * (d2 + log_det_S)
    big = 1e6 + 10.0 * float(np.abs(nll[ok]).max())
    rows, cols = linear_sum_assignment(np.where(ok, nll, big))
    keep = ok[rows, cols]
    return _pairs(rows[keep], cols[keep])


def unique_pairs(ok: NDArray[np.bool_]) -> tuple[np.ndarray, np.ndarray] | None:
    """The allowed pairs ``ok`` (n, m) as (rows, columns) in row order when there is at most
    one per row and per column (also when there is none), else None.

    Then every optimal assignment with a prohibitive cost outside ``ok`` (larger than the
    magnitude of any allowed cost) contains exactly these allowed pairs: dropping one of them
    for a prohibitive pair costs more than it saves. So they need no solver (whose rows come
    sorted too).
    """
    rows, cols = np.nonzero(ok)
    r, c = rows.tolist(), cols.tolist()
    if len(set(r)) == len(r) and len(set(c)) == len(c):
        return rows, cols
    return None


def _pairs(rows: np.ndarray, cols: np.ndarray) -> NDArray[np.int64]:
    """(m, 2) int64 array of (row, column) pairs."""
    out = np.empty((len(rows), 2), dtype=np.int64)
    out[:, 0] = rows
    out[:, 1] = cols
    return out
