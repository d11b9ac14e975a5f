"""Interacting-multiple-model (IMM) velocity estimation for the obstacle tracks.

The tracker's filter of docs/methods.md §5 is a constant-velocity (CV) Kalman filter on the 9-D state
(p, v, s) in W (m, m/s, m). One white-acceleration level cannot serve a walker both on the
straight part of its path (a low level averages the detector's position noise) and at a
turnaround (the velocity reverses by ~2.4 m/s within ~0.4 s: a low level lags by a second).
The IMM (Blom & Bar-Shalom 1988; Bar-Shalom, Li & Kirubarajan, *Estimation with
Applications to Tracking and Navigation*, 2001, Sec. 11.6) runs r CV filters with the same
F and H (docs/methods.md §5) but different process-noise densities q_j (m^2/s^3), and a Markov chain on
the active model with switching rates lambda_ij (1/s). One cycle per frame:

1. mixing: predicted model probabilities c_j = sum_i Pi_ij mu_i with Pi = expm(Lambda dt);
   mixing weights mu_i|j = Pi_ij mu_i / c_j; each model starts from the mixed moments
   x0_j = sum_i mu_i|j x_i, P0_j = sum_i mu_i|j (P_i + (x_i - x0_j)(x_i - x0_j)^T);
2. prediction of each model with its own Q(dt, q_j) (:func:`mavtool.track.kalman.predict`);
3. update (tracks with a detection): each model's Kalman update, model likelihood
   L_j = N(y_j; 0, S_j), mu_j = L_j c_j / sum_k L_k c_k; tracks without one keep mu = c;
4. output: the moment-matched combination x = sum_j mu_j x_j,
   P = sum_j mu_j (P_j + (x_j - x)(x_j - x)^T), which the tracker uses for association,
   reporting and the planner's prediction (Eq. 5-16..5-19), unchanged.

The estimator is causal (no smoothing), as the planner needs it online. It is enabled by
``TrackParams.imm`` (off by default: see that parameter for why). All arrays are
stacked over tracks (n) and models (r): x (n, r, 9), P (n, r, 9, 9), mu (n, r).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from mavtool.geometry import FloatArray
from mavtool.track import kalman
from mavtool.track.steps import FAST_TRACK_KERNELS, TrackKernels


@dataclass(frozen=True)
class ImmModels:
    """The IMM's model set.

    Attributes:
        accel_psd: (r,) white-acceleration densities of the CV models, m^2/s^3.
        rates: (r, r) switching rates lambda_ij from model i to model j, 1/s (diagonal ignored).
        prior: (r,) model probabilities of a new track.
        size_psd: random-walk density of the size, m^2/s (all models).
    """

    accel_psd: tuple[float, ...]
    rates: tuple[tuple[float, ...], ...]
    prior: tuple[float, ...]
    size_psd: float

    def __post_init__(self) -> None:
        r = len(self.accel_psd)
        if r < 1 or len(self.prior) != r or len(self.rates) != r or any(len(row) != r for row in self.rates):
            raise ValueError("IMM model set: accel_psd, prior and rates must have matching sizes")
        if min(self.accel_psd) <= 0 or min(self.prior) < 0 or sum(self.prior) <= 0:
            raise ValueError("IMM model set: densities must be positive and the prior non-negative")
        if any(self.rates[i][j] < 0 for i in range(r) for j in range(r) if i != j):
            raise ValueError("IMM model set: switching rates must be non-negative")

    @property
    def r(self) -> int:
        return len(self.accel_psd)

    def transition(self, dt: float) -> FloatArray:
        """Pi(dt) (r, r): Pi_ij = P(model j at t + dt | model i at t) = expm(Lambda dt)."""
        lam = np.array(self.rates, dtype=np.float64)
        np.fill_diagonal(lam, 0.0)
        np.fill_diagonal(lam, -lam.sum(axis=1))
        Pi: FloatArray = np.clip(expm(lam * dt), 0.0, None)
        return Pi / Pi.sum(axis=1, keepdims=True)


def two_model(q_low: float, q_high: float, mean_straight: float, mean_turn: float, size_psd: float) -> ImmModels:
    """The usual two-model set: quiet CV (q_low) and manoeuvre CV (q_high), with mean
    sojourn times ``mean_straight`` and ``mean_turn`` (s); a new track starts in the quiet
    model with the stationary probability."""
    a, b = 1.0 / mean_straight, 1.0 / mean_turn
    p0 = b / (a + b)
    return ImmModels((q_low, q_high), ((0.0, a), (b, 0.0)), (p0, 1.0 - p0), size_psd)


def combine(x: FloatArray, P: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Moment-matched Gaussian of a mixture: x (..., r, 9), P (..., r, 9, 9), weights w (..., r)
    summing to 1 over r -> mean (..., 9), covariance (..., 9, 9)."""
    xm = np.einsum("...j,...ji->...i", w, x)
    d = x - xm[..., None, :]
    Pm = np.einsum("...j,...jik->...ik", w, P + d[..., :, None] * d[..., None, :])
    return xm, kalman.symmetrise(Pm)


class ImmBank:
    """IMM states of all tracks (rows in the tracker's track order); ``kernels``: the Kalman
    steps (predict, update, likelihood) of each model (default: the shipped fast ones)."""

    def __init__(self, models: ImmModels, kernels: TrackKernels = FAST_TRACK_KERNELS) -> None:
        self.models = models
        self.kernels = kernels
        r = models.r
        self.x = np.zeros((0, r, 9))
        self.P = np.zeros((0, r, 9, 9))
        self.mu = np.zeros((0, r))
        self._prior = np.asarray(models.prior, dtype=np.float64) / float(sum(models.prior))

    def __len__(self) -> int:
        return len(self.mu)

    def output(self, idx: np.ndarray | slice = slice(None)) -> tuple[FloatArray, FloatArray]:
        """Combined state (m, 9) and covariance (m, 9, 9) of the tracks ``idx``."""
        return combine(self.x[idx], self.P[idx], self.mu[idx])

    def predict(self, dt: float) -> tuple[FloatArray, FloatArray]:
        """Mix and propagate every track by ``dt`` s (>= 0); returns the combined (n, 9), (n, 9, 9)."""
        n = len(self.mu)
        if n == 0:
            return np.zeros((0, 9)), np.zeros((0, 9, 9))
        Pi = self.models.transition(dt)
        c = self.mu @ Pi  # (n, r) predicted model probabilities
        c = np.maximum(c, 1e-300)
        w = self.mu[:, :, None] * Pi[None, :, :] / c[:, None, :]  # (n, i, j) mixing weights mu_i|j
        x0 = np.einsum("nij,nik->njk", w, self.x)  # (n, j, 9)
        d = self.x[:, :, None, :] - x0[:, None, :, :]  # (n, i, j, 9)
        P0 = np.einsum("nij,nijkl->njkl", w, self.P[:, :, None, :, :] + d[..., :, None] * d[..., None, :])
        for j, q in enumerate(self.models.accel_psd):
            x0[:, j], P0[:, j] = self.kernels.predict(x0[:, j], P0[:, j], dt, q, self.models.size_psd)
        self.x, self.P, self.mu = x0, P0, c / c.sum(axis=1, keepdims=True)
        return self.output()

    def update(self, ti: np.ndarray, z: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Update tracks ``ti`` (m,) with measurements z (m, 6), R (m, 6, 6); returns their
        combined states (m, 9) and covariances (m, 9, 9)."""
        m, r = len(ti), self.models.r
        x, P = self.x[ti], self.P[ti]  # (m, r, 9), (m, r, 9, 9)
        zr = np.repeat(z[:, None, :], r, axis=1).reshape(m * r, 6)
        Rr = np.repeat(R[:, None, :, :], r, axis=1).reshape(m * r, 6, 6)
        xf, Pf = x.reshape(m * r, 9), P.reshape(m * r, 9, 9)
        y = zr - xf @ kalman.H_MEAS.T
        S = kalman.H_MEAS @ Pf @ kalman.H_MEAS.T + Rr
        d2, ld = self.kernels.mahalanobis2_log_det(y, S)
        loglik = -0.5 * (d2 + ld)
        xu, Pu = self.kernels.update_many(xf, Pf, zr, Rr)
        ll = loglik.reshape(m, r) + np.log(np.maximum(self.mu[ti], 1e-300))
        ll -= ll.max(axis=1, keepdims=True)
        mu = np.exp(ll)
        self.mu[ti] = mu / mu.sum(axis=1, keepdims=True)
        self.x[ti], self.P[ti] = xu.reshape(m, r, 9), Pu.reshape(m, r, 9, 9)
        return self.output(ti)

    def spawn(self, x0: FloatArray, P0: FloatArray) -> None:
        """Append new tracks with states (m, 9), covariances (m, 9, 9), prior model probabilities."""
        r = self.models.r
        m = len(x0)
        self.x = np.concatenate([self.x, np.repeat(x0[:, None], r, axis=1)])
        self.P = np.concatenate([self.P, np.repeat(P0[:, None], r, axis=1)])
        self.mu = np.concatenate([self.mu, np.tile(self._prior, (m, 1))])

    def keep(self, mask: np.ndarray) -> None:
        """Keep only the tracks where ``mask`` (n,) is true."""
        self.x, self.P, self.mu = self.x[mask], self.P[mask], self.mu[mask]

    def reset_velocity(self, ti: np.ndarray, sigma_v: float) -> tuple[FloatArray, FloatArray]:
        """Velocity covariance of tracks ``ti`` set to sigma_v^2 I (m/s), decorrelated from
        position and size, in every model; model probabilities back to the prior. Returns
        their combined states and covariances."""
        self.P[ti, :, 3:6, :] = 0.0
        self.P[ti, :, :, 3:6] = 0.0
        self.P[ti, :, 3:6, 3:6] = sigma_v**2 * np.eye(3)
        self.mu[ti] = self._prior
        return self.output(ti)
