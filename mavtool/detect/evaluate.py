"""Evaluation against obstacle ground truth: facade errors (Fig. 5-7), tracking errors (Table 5-1).

Facades are taken in the camera's heading frame H (origin at the camera, x along its
horizontal forward direction, y left, z up): front x - l/2, back x + l/2, left y + w/2,
right y - w/2, top z + h/2, bottom z - h/2. A true box (centre, size, orientation)
gives its facades as the extremes of its eight corners in H, so a yawed true box is
handled exactly. Errors are signed, estimate minus truth, metres.

Detections and true boxes are matched per frame by one global assignment (Hungarian)
on the horizontal centre distance, gated at ``max_dist``; tracks are matched to true
obstacles likewise on the 3-D distance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from mavtool.geometry import FloatArray, yaw_matrix

FACADES = ("top", "bottom", "left", "right", "front", "back")


@dataclass(frozen=True)
class TruthBoxes:
    """True obstacles at one instant: ids (n,), centres p_W (n, 3), sizes (n, 3), R_W_O (n, 3, 3)."""

    ids: np.ndarray
    p_W: FloatArray
    size: FloatArray
    R_W_O: FloatArray
    v_W: FloatArray | None = None

    def __len__(self) -> int:
        return len(self.ids)


def cube_facades(p_H: FloatArray, size: FloatArray) -> FloatArray:
    """(n, 6) facades (top, bottom, left, right, front, back) of H-aligned cubes."""
    x, y, z = p_H[:, 0], p_H[:, 1], p_H[:, 2]
    length, w, h = size[:, 0], size[:, 1], size[:, 2]
    return np.stack([z + h / 2, z - h / 2, y + w / 2, y - w / 2, x - length / 2, x + length / 2], axis=1)


def box_facades(p_H: FloatArray, size: FloatArray, R_H_O: FloatArray) -> FloatArray:
    """(n, 6) facades of oriented boxes from their corners' extremes in H."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    corners_O = 0.5 * signs[None, :, :] * size[:, None, :]  # (n, 8, 3)
    corners = np.einsum("nij,nkj->nki", R_H_O, corners_O) + p_H[:, None, :]
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    return np.stack([hi[:, 2], lo[:, 2], hi[:, 1], lo[:, 1], lo[:, 0], hi[:, 0]], axis=1)


def heading_frame(p_W_cam: FloatArray, yaw: float) -> tuple[FloatArray, FloatArray]:
    """R_W_H and origin of the heading frame of a camera at ``p_W_cam`` with ``yaw``."""
    return yaw_matrix(yaw), np.asarray(p_W_cam, dtype=np.float64)


def match(a: FloatArray, b: FloatArray, max_dist: float) -> np.ndarray:
    """Optimal one-to-one (i, j) pairs of points a (n, k) and b (m, k) closer than max_dist."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    cost = np.where(d <= max_dist, d, 1e6)
    r, c = linear_sum_assignment(cost)
    keep = d[r, c] <= max_dist
    return np.stack([r[keep], c[keep]], axis=1).astype(np.int64)


@dataclass
class FacadeErrors:
    """Facade comparison per true obstacle: times (n,), estimated and true facades (n, 6)."""

    t: dict[int, list[float]] = field(default_factory=dict)
    est: dict[int, list[FloatArray]] = field(default_factory=dict)
    true: dict[int, list[FloatArray]] = field(default_factory=dict)

    def add_frame(
        self, t: float, p_W: FloatArray, size: FloatArray, yaw: float, p_W_cam: FloatArray, truth: TruthBoxes,
        max_dist: float = 1.0,
    ) -> None:
        """Match one frame's detections (n, 3) to the truth and store their facades."""
        R_W_H, o = heading_frame(p_W_cam, yaw)
        p_H = (np.asarray(p_W).reshape(-1, 3) - o) @ R_W_H
        q_H = (truth.p_W - o) @ R_W_H
        pairs = match(p_H[:, :2], q_H[:, :2], max_dist)
        if len(pairs) == 0:
            return
        est = cube_facades(p_H[pairs[:, 0]], np.asarray(size).reshape(-1, 3)[pairs[:, 0]])
        R_H_O = np.einsum("ji,njk->nik", R_W_H, truth.R_W_O[pairs[:, 1]])
        tru = box_facades(q_H[pairs[:, 1]], truth.size[pairs[:, 1]], R_H_O)
        for k, (_, j) in enumerate(pairs):
            oid = int(truth.ids[j])
            self.t.setdefault(oid, []).append(t)
            self.est.setdefault(oid, []).append(est[k])
            self.true.setdefault(oid, []).append(tru[k])

    def arrays(self, oid: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        return np.asarray(self.t[oid]), np.asarray(self.est[oid]), np.asarray(self.true[oid])

    def summary(self) -> dict[str, dict[str, dict[str, float]]]:
        """Per obstacle and facade: mean (signed), std, mean absolute error, frames."""
        out: dict[str, dict[str, dict[str, float]]] = {}
        for oid in sorted(self.t):
            _, est, tru = self.arrays(oid)
            err = est - tru
            out[str(oid)] = {
                name: {
                    "mean": float(err[:, i].mean()),
                    "std": float(err[:, i].std()),
                    "mean_abs": float(np.abs(err[:, i]).mean()),
                    "frames": float(len(err)),
                }
                for i, name in enumerate(FACADES)
            }
        return out


@dataclass
class TrackingErrors:
    """Tracking comparison per true obstacle (Table 5-1): position and velocity errors."""

    max_dist: float = 1.0
    t: dict[int, list[float]] = field(default_factory=dict)
    track_id: dict[int, list[int]] = field(default_factory=dict)
    p_est: dict[int, list[FloatArray]] = field(default_factory=dict)
    v_est: dict[int, list[FloatArray]] = field(default_factory=dict)
    p_true: dict[int, list[FloatArray]] = field(default_factory=dict)
    v_true: dict[int, list[FloatArray]] = field(default_factory=dict)
    seen: dict[int, list[bool]] = field(default_factory=dict)

    def add_frame(
        self, t: float, ids: Sequence[int], p_W: FloatArray, v_W: FloatArray, truth: TruthBoxes,
        seen: Sequence[bool] | None = None,
    ) -> None:
        """Match the frame's (confirmed) tracks to the true obstacles and store the pairs.

        ``seen`` flags the tracks updated by a detection in this frame (the others coast).
        """
        if truth.v_W is None:
            raise ValueError("tracking evaluation needs true velocities")
        p = np.asarray(p_W, dtype=np.float64).reshape(-1, 3)
        v = np.asarray(v_W, dtype=np.float64).reshape(-1, 3)
        for i, j in match(p, truth.p_W, self.max_dist):
            oid = int(truth.ids[j])
            self.t.setdefault(oid, []).append(t)
            self.track_id.setdefault(oid, []).append(int(ids[i]))
            self.p_est.setdefault(oid, []).append(p[i])
            self.v_est.setdefault(oid, []).append(v[i])
            self.p_true.setdefault(oid, []).append(truth.p_W[j])
            self.v_true.setdefault(oid, []).append(truth.v_W[j])
            self.seen.setdefault(oid, []).append(True if seen is None else bool(seen[i]))

    def summary(self) -> dict[str, dict[str, float | int | list[int]]]:
        """Per obstacle: mean position error m, mean velocity error m/s, frames, id switches;
        ``*_seen`` over the frames where the matched track had a detection (not coasting)."""
        out: dict[str, dict[str, float | int | list[int]]] = {}
        for oid in sorted(self.t):
            ep = np.linalg.norm(np.asarray(self.p_est[oid]) - np.asarray(self.p_true[oid]), axis=1)
            ev = np.linalg.norm(np.asarray(self.v_est[oid]) - np.asarray(self.v_true[oid]), axis=1)
            ids = np.asarray(self.track_id[oid])
            switches = int(np.count_nonzero(ids[1:] != ids[:-1]))
            seen = np.asarray(self.seen[oid], dtype=bool)
            out[str(oid)] = {
                "position_error": float(ep.mean()),
                "velocity_error": float(ev.mean()),
                "position_error_seen": float(ep[seen].mean()) if seen.any() else float("nan"),
                "velocity_error_seen": float(ev[seen].mean()) if seen.any() else float("nan"),
                "frames_seen": int(seen.sum()),
                "position_rmse": float(np.sqrt(np.mean(ep**2))),
                "velocity_rmse": float(np.sqrt(np.mean(ev**2))),
                "frames": len(ep),
                "id_switches": switches,
                "track_ids": sorted({int(i) for i in ids}),
            }
        return out
