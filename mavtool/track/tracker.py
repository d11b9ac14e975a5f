"""Multi-obstacle tracker: predict, associate, update, spawn, coast, delete (SPEC §5).

All quantities in the world frame W: positions m, velocities m/s, sizes m (l, w, h
along the obstacle's heading frame), times s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.detect.params import TrackParams
from mavtool.geometry import FloatArray
from mavtool.track import kalman
from mavtool.track.associate import assign, gate_threshold


@dataclass(frozen=True)
class Track:
    """Snapshot of one track.

    Attributes:
        id: stable integer id.
        x: (9,) state p, v, s.  P: (9, 9) covariance.
        yaw: heading of the size axes in W, rad (from the last detection).
        hits: number of associated detections.  last_seen: time of the last one, s.
        t: time of this snapshot, s.
    """

    id: int
    x: FloatArray
    P: FloatArray
    yaw: float
    hits: int
    last_seen: float
    t: float

    @property
    def p(self) -> FloatArray:
        return self.x[:3]

    @property
    def v(self) -> FloatArray:
        return self.x[3:6]

    @property
    def size(self) -> FloatArray:
        return self.x[6:]

    @property
    def cov_p(self) -> FloatArray:
        return self.P[:3, :3]

    @property
    def cov_v(self) -> FloatArray:
        return self.P[3:6, 3:6]


def bounded(cov: FloatArray, sigma_max: float) -> FloatArray:
    """Covariance with its eigenvalues clipped to sigma_max^2 (same eigenvectors)."""
    w, V = np.linalg.eigh(kalman.symmetrise(cov))
    w = np.clip(w, 0.0, sigma_max**2)
    out: FloatArray = (V * w) @ V.T
    return out


def predict(
    track: Track, horizon: float, dt: float = 0.06, sigma_v_max: float = TrackParams.sigma_v_max
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Future positions and covariances for the planner (Eq. 5-16..5-19, SPEC §5).

    Defaults: the paper's MPC step dt = 60 ms and the tracker's velocity bound.

    p_{k+1} = p_k + v dt and Sigma_{k+1} = Sigma_k + Sigma_v dt^2 with Sigma_v the track's
    velocity covariance bounded to ``sigma_v_max`` (m/s) per principal axis.

    Returns:
        t (N+1,) seconds from now (0, dt, ..., N dt with N = round(horizon / dt)),
        p (N+1, 3) positions, Sigma (N+1, 3, 3) position covariances.
    """
    n = round(horizon / dt)
    k = np.arange(n + 1, dtype=np.float64)
    t = k * dt
    p = track.p[None, :] + t[:, None] * track.v[None, :]
    Sv = bounded(track.cov_v, sigma_v_max)
    Sigma = track.cov_p[None, :, :] + (k * dt**2)[:, None, None] * Sv[None, :, :]
    return t, p, Sigma


class Tracker:
    """Tracks obstacles over frames; call :meth:`step` once per depth frame."""

    def __init__(self, params: TrackParams | None = None) -> None:
        self.params = params or TrackParams()
        self.gate = gate_threshold(self.params.gate_prob, 6)
        self.x = np.zeros((0, 9))
        self.P = np.zeros((0, 9, 9))
        self.ids = np.zeros(0, dtype=np.int64)
        self.yaw = np.zeros(0)
        self.hits = np.zeros(0, dtype=np.int64)
        self.last_seen = np.zeros(0)
        self.t: float | None = None
        self._next_id = 0

    def __len__(self) -> int:
        return len(self.ids)

    def step(
        self,
        t: float,
        p_W: FloatArray,
        size: FloatArray,
        cov_p: FloatArray,
        cov_s: FloatArray,
        yaw: FloatArray | None = None,
        p_W_cam: FloatArray | None = None,
        cov_ps: FloatArray | None = None,
    ) -> list[Track]:
        """Advance to time ``t`` (s) with this frame's detections and return all tracks.

        Args:
            p_W, size: (n, 3) detection centres and sizes; cov_p, cov_s: (n, 3, 3).
            yaw: (n,) heading of each detection's size axes, rad.
            p_W_cam: camera position, for deleting tracks that are too far away.
            cov_ps: (n, 3, 3) cross-covariance of position and size (default 0).
        Raises:
            ValueError: if ``t`` goes backwards.
        """
        par = self.params
        n_det = len(p_W)
        if self.t is not None:
            dt = t - self.t
            if dt < 0:
                raise ValueError(f"time went backwards by {-dt:.6f} s")
            if len(self) and dt > 0:
                self.x, self.P = kalman.predict(self.x, self.P, dt, par.accel_psd, par.size_psd)
        self.t = t
        z = np.concatenate([np.asarray(p_W, float).reshape(-1, 3), np.asarray(size, float).reshape(-1, 3)], axis=1)
        R = np.zeros((n_det, 6, 6))
        R[:, :3, :3] = cov_p
        R[:, 3:, 3:] = cov_s
        if cov_ps is not None:
            R[:, :3, 3:] = cov_ps
            R[:, 3:, :3] = np.swapaxes(np.asarray(cov_ps), -1, -2)
        yaw_d = np.zeros(n_det) if yaw is None else np.asarray(yaw, float)
        pairs = np.zeros((0, 2), dtype=np.int64)
        if len(self) and n_det:
            y, S = kalman.innovation(self.x, self.P, z, R)
            pairs = assign(kalman.mahalanobis2(y, S), kalman.log_det(S), self.gate)
        if par.reacquire and len(self) and n_det:
            pairs = self._reacquire(pairs, t, z, R)
        if len(pairs):
            ti, di = pairs[:, 0], pairs[:, 1]
            self.x[ti], self.P[ti] = kalman.update_many(self.x[ti], self.P[ti], z[di], R[di])
            self.hits[ti] += 1
            self.last_seen[ti] = t
            self.yaw[ti] = yaw_d[di]
        # new tracks from unassociated detections, v = 0
        new = np.setdiff1d(np.arange(n_det), pairs[:, 1])
        if len(new):
            x0 = np.zeros((len(new), 9))
            x0[:, :3] = z[new, :3]
            x0[:, 6:] = z[new, 3:]
            P0 = np.zeros((len(new), 9, 9))
            P0[:, :3, :3] = R[new, :3, :3]
            P0[:, 3:6, 3:6] = par.init_sigma_v**2 * np.eye(3)
            P0[:, 6:, 6:] = R[new, 3:, 3:]
            P0[:, :3, 6:] = R[new, :3, 3:]
            P0[:, 6:, :3] = R[new, 3:, :3]
            ids = np.arange(self._next_id, self._next_id + len(new))
            self._next_id += len(new)
            self.x = np.concatenate([self.x, x0])
            self.P = np.concatenate([self.P, P0])
            self.ids = np.concatenate([self.ids, ids])
            self.yaw = np.concatenate([self.yaw, yaw_d[new]])
            self.hits = np.concatenate([self.hits, np.ones(len(new), dtype=np.int64)])
            self.last_seen = np.concatenate([self.last_seen, np.full(len(new), t)])
        # deletion: unseen too long, or too far from the camera
        keep = t - self.last_seen <= par.max_coast
        if p_W_cam is not None and len(self):
            keep &= np.linalg.norm(self.x[:, :3] - np.asarray(p_W_cam, float), axis=1) <= par.max_distance
        if not keep.all():
            self.x, self.P, self.ids = self.x[keep], self.P[keep], self.ids[keep]
            self.yaw, self.hits, self.last_seen = self.yaw[keep], self.hits[keep], self.last_seen[keep]
        return self.tracks()

    def _reacquire(self, pairs: np.ndarray, t: float, z: FloatArray, R: FloatArray) -> np.ndarray:
        """Second association stage: tracks unseen for a while (coasting through an
        occlusion) against the still unassociated detections, on position only.

        An obstacle that reappears from behind another is often only partly visible, so
        its size disagrees with the track's; its position decides (chi-square gate,
        3 dof, same probability).
        """
        free_t = np.setdiff1d(np.flatnonzero(t - self.last_seen > 0), pairs[:, 0])
        free_d = np.setdiff1d(np.arange(len(z)), pairs[:, 1])
        if len(free_t) == 0 or len(free_d) == 0:
            return pairs
        x = self.x[free_t]
        P = self.P[free_t]
        y = z[None, free_d, :3] - x[:, None, :3]
        S = P[:, None, :3, :3] + R[None, free_d, :3, :3]
        d2 = kalman.mahalanobis2(y, S)
        more = assign(d2, kalman.log_det(S), gate_threshold(self.params.gate_prob, 3))
        if len(more) == 0:
            return pairs
        extra = np.stack([free_t[more[:, 0]], free_d[more[:, 1]]], axis=1)
        return np.concatenate([pairs, extra]).astype(np.int64)

    def tracks(self, confirmed_only: bool = False) -> list[Track]:
        """Current tracks (only those with at least ``min_hits`` hits if ``confirmed_only``)."""
        t = float(self.t) if self.t is not None else 0.0
        return [
            Track(int(self.ids[i]), self.x[i].copy(), self.P[i].copy(), float(self.yaw[i]), int(self.hits[i]),
                  float(self.last_seen[i]), t)
            for i in range(len(self))
            if not confirmed_only or self.hits[i] >= self.params.min_hits
        ]
