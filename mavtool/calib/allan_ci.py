"""Confidence intervals of the overlapping Allan deviation (NIST SP1065 Sec. 5.3, Table 5).

The equivalent degrees of freedom (edf) use Howe's simple approximations for the overlapping
ADEV, chosen per point from the power-law noise type:

- white PM   (ADEV slope -1):   edf = (N+1)(N-2m) / (2(N-m))
- flicker PM (slope ~ -1):      edf = exp(sqrt(ln((N-1)/(2m)) ln((2m+1)(N-1)/4)))
- white FM   (slope -1/2):      edf = [3(N-1)/(2m) - 2(N-2)/N] 4m^2/(4m^2+5)
- flicker FM (slope 0):         edf = 2(N-2)^2/(2.3N-4.9) for m = 1, 5N^2/(4m(N+3m)) for m >= 2
- random-walk FM (slope +1/2):  edf = (N-2)/m ((N-1)^2 - 3m(N-1) + 4m^2)/(N-3)^2

with N the number of phase points and m the averaging factor. For an IMU, rate white noise is
"white FM" and the bias random walk is "random-walk FM". The interval of sigma at confidence p
is ``sigma sqrt(edf / chi2.ppf((1+p)/2, edf)) .. sigma sqrt(edf / chi2.ppf((1-p)/2, edf))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: noise type -> ADEV log-log slope mu (sigma ~ tau^mu)
NOISE_SLOPES: dict[str, float] = {"white_pm": -1.0, "white_fm": -0.5, "flicker_fm": 0.0, "rw_fm": 0.5}


def edf_overlapping_adev(n_phase: ArrayLike, m: ArrayLike, noise: str) -> NDArray[np.float64]:
    """Equivalent degrees of freedom of the overlapping ADEV (SP1065 Table 5), at least 1.

    n_phase: number of phase points N (rate samples + 1), m: averaging factors; broadcast.
    noise: one of 'white_pm', 'flicker_pm', 'white_fm', 'flicker_fm', 'rw_fm'.
    """
    n = np.asarray(n_phase, dtype=np.float64)
    mm = np.asarray(m, dtype=np.float64)
    n, mm = np.broadcast_arrays(n, mm)
    with np.errstate(divide="ignore", invalid="ignore"):
        if noise == "white_pm":
            edf = (n + 1.0) * (n - 2.0 * mm) / (2.0 * (n - mm))
        elif noise == "flicker_pm":
            edf = np.exp(np.sqrt(np.log((n - 1.0) / (2.0 * mm)) * np.log((2.0 * mm + 1.0) * (n - 1.0) / 4.0)))
        elif noise == "white_fm":
            edf = (3.0 * (n - 1.0) / (2.0 * mm) - 2.0 * (n - 2.0) / n) * 4.0 * mm**2 / (4.0 * mm**2 + 5.0)
        elif noise == "flicker_fm":
            edf = np.where(
                mm == 1, 2.0 * (n - 2.0) ** 2 / (2.3 * n - 4.9), 5.0 * n**2 / (4.0 * mm * (n + 3.0 * mm))
            )
        elif noise == "rw_fm":
            edf = (n - 2.0) / mm * ((n - 1.0) ** 2 - 3.0 * mm * (n - 1.0) + 4.0 * mm**2) / (n - 3.0) ** 2
        else:
            raise ValueError(f"unknown noise type {noise!r}")
    edf = np.where(np.isfinite(edf), edf, 1.0)
    return np.maximum(edf, 1.0)


def noise_type_from_slope(slope: ArrayLike) -> NDArray[np.str_]:
    """Nearest power-law noise type of an ADEV log-log slope ('white_pm' ... 'rw_fm')."""
    names = list(NOISE_SLOPES)
    ref = np.array([NOISE_SLOPES[k] for k in names])
    s = np.asarray(slope, dtype=np.float64)
    idx = np.argmin(np.abs(s[..., None] - ref), axis=-1)
    return np.array(names)[idx]


@dataclass(frozen=True)
class AdevInterval:
    """Per-point confidence interval: edf and the lower/upper ADEV bounds (same unit as ADEV)."""

    edf: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    confidence: float

    @property
    def log_halfwidth(self) -> NDArray[np.float64]:
        """Half the width of the interval in natural log: a relative 1-sigma-like uncertainty."""
        return 0.5 * (np.log(self.upper) - np.log(self.lower))


def adev_interval(
    adev: ArrayLike, m: ArrayLike, n_phase: ArrayLike, slope: ArrayLike, confidence: float = 0.683
) -> AdevInterval:
    """Chi-square confidence interval of each ADEV point; noise type from its local slope."""
    from scipy.stats import chi2

    sigma = np.asarray(adev, dtype=np.float64)
    kinds = noise_type_from_slope(slope)
    kinds = np.broadcast_to(kinds, sigma.shape)
    m_b = np.broadcast_to(np.asarray(m, dtype=np.float64), sigma.shape)
    n_b = np.broadcast_to(np.asarray(n_phase, dtype=np.float64), sigma.shape)
    edf = np.ones(sigma.shape)
    for kind in NOISE_SLOPES:
        sel = kinds == kind
        if np.any(sel):
            edf[sel] = edf_overlapping_adev(n_b[sel], m_b[sel], kind)
    lo_q = chi2.ppf(0.5 * (1.0 + confidence), edf)
    hi_q = chi2.ppf(0.5 * (1.0 - confidence), edf)
    lower = sigma * np.sqrt(edf / lo_q)
    upper = sigma * np.sqrt(edf / hi_q)
    return AdevInterval(edf=edf, lower=lower, upper=upper, confidence=confidence)
