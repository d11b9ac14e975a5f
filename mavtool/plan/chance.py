"""Linearised collision chance constraints (paper Eq. 13-14, docs/methods.md §6).

MAV sphere (radius r) at ``p ~ N(p_hat, Sigma)``, obstacle ellipsoid at ``p_o ~ N(p_o_hat, Sigma_o)``
with semi-axes (a, b, c) and orientation ``R_o`` (``R_W_O``, world <- obstacle frame).
Collision region ``(p - p_o)^T Omega (p - p_o) <= 1`` with
``Omega = R_o diag(1/(a+r)^2, 1/(b+r)^2, 1/(c+r)^2) R_o^T`` (in world coordinates; the
the paper's ``R_o^T diag R_o`` (docs/methods.md §6.3) is the same matrix written with ``R_o = R_O_W``).

``Pr(collision) <= delta`` is replaced by the deterministic constraint
``n^T Omega^(1/2) (p - p_o) - 1 >= erfinv(1 - 2 delta) sqrt(2 n^T Omega^(1/2) (Sigma + Sigma_o) Omega^(1/2) n)``,
``n = Omega^(1/2) (p - p_o) / ||Omega^(1/2) (p - p_o)||``. ``erfinv(1 - 2 delta) sqrt(2)`` is
the standard normal quantile ``Phi^-1(1 - delta)``. In the sphere-normalised space
``Omega^(1/2)`` maps the region to the unit ball; linearising at the closest boundary
point along n gives a half-space whose violation probability is exactly delta.
"""

from __future__ import annotations

from statistics import NormalDist

import numpy as np

from mavtool.geometry import FloatArray


def omega(semi_axes: FloatArray, r_mav: float, R_W_O: FloatArray | None = None) -> FloatArray:
    """Omega (..., 3, 3) (1/m^2) of the inflated ellipsoid ``semi_axes + r_mav``."""
    s = np.asarray(semi_axes, dtype=np.float64) + r_mav
    D = np.zeros((*s.shape[:-1], 3, 3))
    D[..., [0, 1, 2], [0, 1, 2]] = 1.0 / s**2
    if R_W_O is None:
        return D
    return np.asarray(R_W_O @ D @ np.swapaxes(R_W_O, -1, -2))


def omega_sqrt(semi_axes: FloatArray, r_mav: float, R_W_O: FloatArray | None = None) -> FloatArray:
    """The symmetric square root Omega^(1/2) (..., 3, 3) (1/m)."""
    s = np.asarray(semi_axes, dtype=np.float64) + r_mav
    D = np.zeros((*s.shape[:-1], 3, 3))
    D[..., [0, 1, 2], [0, 1, 2]] = 1.0 / s
    if R_W_O is None:
        return D
    return np.asarray(R_W_O @ D @ np.swapaxes(R_W_O, -1, -2))


def quantile(delta: float) -> float:
    """erfinv(1 - 2 delta) sqrt(2) = Phi^-1(1 - delta)."""
    return NormalDist().inv_cdf(1.0 - delta)


def chance_margin(
    p: FloatArray, p_o: FloatArray, Omega_half: FloatArray, Sigma_sum: FloatArray, delta: float
) -> FloatArray:
    """Left side minus right side of Eq. 14 (>= 0 means the chance constraint holds).

    Args:
        p, p_o: MAV and obstacle mean positions (..., 3), m, frame W.
        Omega_half: Omega^(1/2) (..., 3, 3), 1/m.
        Sigma_sum: Sigma + Sigma_o (..., 3, 3), m^2.
        delta: collision probability bound.
    """
    z = np.einsum("...ij,...j->...i", Omega_half, np.asarray(p) - np.asarray(p_o))
    nz = np.linalg.norm(z, axis=-1)
    n = z / nz[..., None]
    M = Omega_half @ Sigma_sum @ Omega_half
    var = np.einsum("...i,...ij,...j->...", n, M, n)
    return np.asarray(nz - 1.0 - quantile(delta) * np.sqrt(var))


def collision_probability_linear(
    p: FloatArray, p_o: FloatArray, Omega_half: FloatArray, Sigma_sum: FloatArray
) -> FloatArray:
    """Probability (under the linearisation of Eq. 14) that the relative position crosses
    the tangent half-space of the collision region: ``Phi(-(||z|| - 1) / std)``.

    Equals delta where :func:`chance_margin` is 0; used to report predicted collision
    probabilities along a plan.
    """
    z = np.einsum("...ij,...j->...i", Omega_half, np.asarray(p) - np.asarray(p_o))
    nz = np.linalg.norm(z, axis=-1)
    n = z / nz[..., None]
    M = Omega_half @ Sigma_sum @ Omega_half
    std = np.sqrt(np.maximum(np.einsum("...i,...ij,...j->...", n, M, n), 1e-300))
    from scipy.special import ndtr

    return np.asarray(ndtr(-(nz - 1.0) / std))
