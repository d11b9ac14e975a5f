"""Overlapping Allan deviation: the numerics (NIST SP1065 Eq. 11, Stable32 term counts).

Public API (used by the ``allan`` command, other modules and ``bench/bench_allan.py``)::

    overlapping_adev(samples, rate, taus)        -> (taus, adev, counts)   # rate data y
    overlapping_adev_phase(x, rate, taus)        -> (taus, adev, counts)   # phase data x
    overlapping_adev_segments(segments, rate, taus) -> (taus, adev, counts)  # gap-free pieces, pooled
    default_taus(n_samples, rate, per_decade, max_fraction)

Definitions. Rate samples ``y[0..N-1]`` (e.g. accelerometer m/s^2 or gyro rad/s, one axis per
column) are taken at ``rate`` Hz, tau0 = 1/rate. The phase is the running integral
``x[0] = 0, x[k] = tau0 * sum_{i<k} (y[i] - mean(y))`` (N+1 points; removing the mean changes no
second difference but keeps ``x`` small, so rounding stays ~1e-15 relative). For the averaging
factor m (tau = m tau0), with Np phase points::

    sigma^2(tau) = sum_{i=0}^{Np-2m-1} (x[i+2m] - 2 x[i+m] + x[i])^2 / (2 tau^2 (Np - 2m))

and the number of terms is ``Np - 2m`` (Stable32's "#" column, e.g. 999 for 1001 phase points at
m = 1). The result has the unit of ``y`` (adev) at tau in seconds.

Gaps. :func:`overlapping_adev_segments` joins gap-free pieces into one phase record and masks
out every term whose samples reach into another piece (a constant phase offset cancels in a
second difference), so the cost does not grow with the number of pieces; the counts are
``sum_k max(n_k + 1 - 2m, 0)``.

Speed. Each tau is one O(N) pass, computed in cache-sized chunks with preallocated buffers:
``S[i] = x[i+m] - x[i]`` once per chunk (m-sample sums), then ``d = S[i+m] - S[i]``, squared and
summed in place. No BLAS call is used (its threads fight on busy machines) and nothing of size N
is allocated per tau.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: chunk length (float64 elements) of the inner loop: ~1 MiB, the L2 size of common CPUs
_CHUNK = 1 << 17

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def default_taus(n_samples: int, rate: float, per_decade: int = 16, max_fraction: float = 0.25) -> FloatArray:
    """Log-spaced averaging times [s] from tau0 = 1/rate up to ``max_fraction`` of the record length.

    ``per_decade`` points per decade before rounding to integer averaging factors m (duplicates
    removed, so short taus are thinner). The largest m is ``floor(max_fraction * n_samples)``
    (T/4 by default, as Stable32 does for the overlapping ADEV).
    """
    if rate <= 0 or not np.isfinite(rate):
        raise ValueError(f"rate must be positive and finite, got {rate}")
    m_max = int(np.floor(max_fraction * n_samples))
    if m_max < 1:
        return np.empty(0)
    n_points = max(int(np.ceil(np.log10(m_max) * per_decade)) + 1, 1)
    m = np.unique(np.round(np.logspace(0.0, np.log10(m_max), n_points)).astype(np.int64))
    return m.astype(np.float64) / rate


def averaging_factors(taus: ArrayLike, rate: float, n_phase: int) -> IntArray:
    """Integer averaging factors m = round(tau * rate), unique, ascending, each with >= 1 term.

    ``n_phase`` is the number of phase points (N + 1 for N rate samples).
    """
    tau_arr = np.asarray(taus, dtype=np.float64).ravel()
    if not np.all(np.isfinite(tau_arr)):
        raise ValueError("taus must be finite")
    m = np.unique(np.round(tau_arr * rate).astype(np.int64))
    return m[(m >= 1) & (n_phase - 2 * m >= 1)]


def rate_to_phase(samples: ArrayLike, rate: float) -> FloatArray:
    """Phase x [unit*s], shape (axes, N+1), C-contiguous, from rate samples (N,) or (N, axes)."""
    y = np.asarray(samples, dtype=np.float64)
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2:
        raise ValueError(f"samples must be 1-D or (n, axes), got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ValueError("samples contain NaN or inf")
    x = np.zeros((y.shape[1], y.shape[0] + 1))
    for a in range(y.shape[1]):  # per axis: one (N,) temporary, not an (N, axes) copy
        np.cumsum(y[:, a] - y[:, a].mean(), out=x[a, 1:])
    x /= rate
    return x


def _second_difference_sums(x: FloatArray, m: IntArray, seg: NDArray[np.int32] | None = None) -> FloatArray:
    """sum_i (x[i+2m] - 2x[i+m] + x[i])^2 per axis row of ``x`` (axes, Np) and per m -> (len(m), axes).

    ``seg`` (Np - 1,) gives the segment of every rate sample; a term uses samples i .. i+2m-1 and
    counts only when both ends lie in the same segment (no term spans a gap).
    """
    n_axes, n_phase = x.shape
    out = np.zeros((m.size, n_axes))
    buf = np.empty(_CHUNK)
    sbuf = np.empty(2 * _CHUNK)
    valid = np.empty(_CHUNK, dtype=bool)
    for a in range(n_axes):
        xa = x[a]
        for j, mj in enumerate(m.tolist()):
            n_terms = n_phase - 2 * mj
            acc = 0.0
            for i0 in range(0, n_terms, _CHUNK):
                i1 = min(i0 + _CHUNK, n_terms)
                k = i1 - i0
                d = buf[:k]
                if mj <= _CHUNK:
                    s = sbuf[: k + mj]
                    np.subtract(xa[i0 + mj : i1 + 2 * mj], xa[i0 : i1 + mj], out=s)
                    np.subtract(s[mj:], s[:k], out=d)
                else:
                    np.subtract(xa[i0 + 2 * mj : i1 + 2 * mj], xa[i0 + mj : i1 + mj], out=d)
                    np.subtract(d, xa[i0 + mj : i1 + mj], out=d)
                    np.add(d, xa[i0:i1], out=d)
                np.square(d, out=d)
                if seg is not None:
                    v = valid[:k]
                    np.equal(seg[i0:i1], seg[i0 + 2 * mj - 1 : i1 + 2 * mj - 1], out=v)
                    np.multiply(d, v, out=d)
                acc += float(d.sum())
            out[j, a] = acc
    return out


def _adev_from_phase(
    x: FloatArray, rate: float, taus: ArrayLike, lengths: IntArray | None = None
) -> tuple[FloatArray, FloatArray, IntArray]:
    """ADEV of phase ``x`` (axes, Np); ``lengths`` splits its Np - 1 samples into gap-free segments."""
    if rate <= 0 or not np.isfinite(rate):
        raise ValueError(f"rate must be positive and finite, got {rate}")
    longest = x.shape[1] if lengths is None else int(lengths.max()) + 1
    m = averaging_factors(taus, rate, longest)
    if m.size == 0:
        raise ValueError(f"no averaging time has a term: {longest} phase points at {rate} Hz")
    if lengths is None or lengths.size == 1:
        sums = _second_difference_sums(x, m)
        counts = (x.shape[1] - 2 * m).astype(np.int64)
    else:
        seg = np.repeat(np.arange(lengths.size, dtype=np.int32), lengths)
        sums = _second_difference_sums(x, m, seg)
        counts = np.maximum(lengths[None, :] + 1 - 2 * m[:, None], 0).sum(axis=1).astype(np.int64)
    tau = m.astype(np.float64) / rate
    adev = np.sqrt(sums / (2.0 * tau[:, None] ** 2 * counts[:, None]))
    return tau, adev, counts


def _shape_out(adev: FloatArray, one_d: bool) -> FloatArray:
    return adev[:, 0] if one_d else adev


def overlapping_adev(
    samples: ArrayLike, rate: float, taus: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Overlapping Allan deviation of rate samples.

    samples: (N,) or (N, axes) values at ``rate`` Hz (any unit u, e.g. m/s^2, rad/s).
    taus: averaging times [s]; rounded to integer multiples of 1/rate, duplicates and taus without
    any term dropped; default :func:`default_taus` (16 per decade up to T/4).
    Returns (taus [s] (k,), adev [u] (k,) or (k, axes), counts (k,) = number of terms N + 1 - 2m).
    """
    y = np.asarray(samples, dtype=np.float64)
    x = rate_to_phase(y, rate)
    if taus is None:
        taus = default_taus(x.shape[1] - 1, rate)
    tau, adev, counts = _adev_from_phase(x, rate, taus)
    return tau, _shape_out(adev, y.ndim == 1), counts


def overlapping_adev_phase(
    phase: ArrayLike, rate: float, taus: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Overlapping Allan deviation of phase data x [u*s] (Np,) or (Np, axes) sampled at ``rate`` Hz.

    Same core as :func:`overlapping_adev`; counts are Np - 2m (Stable32's "#").
    """
    x_in = np.asarray(phase, dtype=np.float64)
    one_d = x_in.ndim == 1
    x2 = x_in[:, None] if one_d else x_in
    if x2.ndim != 2:
        raise ValueError(f"phase must be 1-D or (n, axes), got shape {x_in.shape}")
    if not np.all(np.isfinite(x2)):
        raise ValueError("phase contains NaN or inf")
    x = np.ascontiguousarray((x2 - x2[0]).T)
    if taus is None:
        taus = default_taus(x.shape[1] - 1, rate)
    tau, adev, counts = _adev_from_phase(x, rate, taus)
    return tau, _shape_out(adev, one_d), counts


def overlapping_adev_segments(
    segments: Sequence[ArrayLike], rate: float, taus: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Overlapping ADEV over several gap-free pieces of one record, pooling terms.

    Each segment holds rate samples (n_k,) or (n_k, axes) at ``rate`` Hz. A term (second
    difference) never spans two segments: the sums of squares and the counts of all segments are
    added per tau, so nothing is averaged over a gap. Taus default to :func:`default_taus` of the
    longest segment. Returns (taus, adev, counts) as :func:`overlapping_adev`.
    """
    arrays = [np.asarray(s, dtype=np.float64) for s in segments]
    if not arrays:
        raise ValueError("no segments")
    one_d = arrays[0].ndim == 1
    arrays = [a[:, None] if a.ndim == 1 else a for a in arrays]
    if len({a.shape[1] for a in arrays}) != 1:
        raise ValueError("segments have different numbers of axes")
    pieces = [a for a in arrays if a.shape[0] >= 2]  # a lone sample has no term at any tau
    if not pieces:
        raise ValueError("every segment is shorter than 2 samples")
    lengths = np.array([a.shape[0] for a in pieces], dtype=np.int64)
    # one phase over the joined pieces: a constant offset cancels in every second difference, and
    # terms whose samples reach into another piece are masked out
    x = rate_to_phase(pieces[0] if len(pieces) == 1 else np.concatenate(pieces, axis=0), rate)
    if taus is None:
        taus = default_taus(int(lengths.max()), rate)
    tau, adev, counts = _adev_from_phase(x, rate, taus, lengths)
    return tau, _shape_out(adev, one_d), counts
