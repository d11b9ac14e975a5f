"""Facade errors of detections against obstacle ground truth (Fig. 5-7).

Facades are taken in the camera's heading frame H (origin at the camera, x along its
horizontal forward direction, y left, z up): front x - l/2, back x + l/2, left y + w/2,
right y - w/2, top z + h/2, bottom z - h/2. A true box (centre, size, orientation)
gives its facades as the extremes of its eight corners in H, so a yawed true box is
handled exactly. Errors are signed, estimate minus truth, metres.

Detections and true boxes are matched per frame by one global assignment (Hungarian)
on the horizontal centre distance, gated at ``max_dist`` (:func:`match`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from mavtool.geometry import FloatArray, yaw_matrix
from mavtool.perception.obstacle_truth import TruthBoxes
from mavtool.track.assignment import unique_pairs

FACADES = ("top", "bottom", "left", "right", "front", "back")


#: facade k of an H-aligned cube is p_H[:, _AXIS[k]] + _SIGN[k] size[:, _AXIS[k]] / 2
_AXIS = np.array([2, 2, 1, 1, 0, 0])
_SIGN = np.array([1.0, -1.0, 1.0, -1.0, -1.0, 1.0])
#: corners of the unit box centred at 0, halved: corner k of a box of size s is _HALF_CORNERS[k] s
_HALF_CORNERS = 0.5 * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
#: facades (top, bottom, left, right, front, back) from [max corner (3), min corner (3)] in H
_FROM_EXTREMES = np.array([2, 5, 1, 4, 3, 0])


def cube_facades(p_H: FloatArray, size: FloatArray) -> FloatArray:
    """(n, 6) facades (top, bottom, left, right, front, back) of H-aligned cubes:
    z + h/2, z - h/2, y + w/2, y - w/2, x - l/2, x + l/2."""
    out: FloatArray = p_H[:, _AXIS] + _SIGN * (size[:, _AXIS] / 2)
    return out


def box_facades(p_H: FloatArray, size: FloatArray, R_H_O: FloatArray) -> FloatArray:
    """(n, 6) facades of oriented boxes from their corners' extremes in H."""
    corners_O = _HALF_CORNERS[None, :, :] * size[:, None, :]  # (n, 8, 3)
    corners = np.einsum("nij,nkj->nki", R_H_O, corners_O) + p_H[:, None, :]
    ext = np.concatenate([corners.max(axis=1), corners.min(axis=1)], axis=1)
    out: FloatArray = ext[:, _FROM_EXTREMES]
    return out


def heading_frame(p_W_cam: FloatArray, yaw: float) -> tuple[FloatArray, FloatArray]:
    """R_W_H and origin of the heading frame of a camera at ``p_W_cam`` with ``yaw``."""
    return yaw_matrix(yaw), np.asarray(p_W_cam, dtype=np.float64)


def match(a: FloatArray, b: FloatArray, max_dist: float) -> np.ndarray:
    """Optimal one-to-one (i, j) pairs of points a (n, k) and b (m, k) closer than max_dist."""
    i, j = _match_indices(a, b, max_dist)
    out = np.empty((len(i), 2), dtype=np.int64)
    out[:, 0] = i
    out[:, 1] = j
    return out


def _match_indices(a: FloatArray, b: FloatArray, max_dist: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`match` as the arrays of i and of j."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    diff = a[:, None, :] - b[None, :, :]
    d = np.sqrt(np.add.reduce(diff * diff, axis=-1))  # = np.linalg.norm(diff, axis=-1)
    ok = d <= max_dist
    only = unique_pairs(ok)  # the solver would take exactly these
    if only is not None:
        return only
    r, c = linear_sum_assignment(np.where(ok, d, 1e6))
    keep = ok[r, c]
    return r[keep], c[keep]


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
        self.add_frame_heading(t, p_W, size, R_W_H, o, truth, max_dist)

    def add_frame_heading(
        self, t: float, p_W: FloatArray, size: FloatArray, R_W_H: FloatArray, p_W_cam: FloatArray,
        truth: TruthBoxes, max_dist: float = 1.0,
    ) -> None:
        """:meth:`add_frame` with the heading frame given: R_W_H (3, 3) (``yaw_matrix(yaw)``) and
        its origin p_W_cam (3,) m."""
        self.add_frames([t], [p_W], [size], np.asarray(R_W_H)[None], np.asarray(p_W_cam)[None], [truth], max_dist)

    def add_frames(
        self, t: Sequence[float], p_W: Sequence[FloatArray], size: Sequence[FloatArray], R_W_H: FloatArray,
        p_W_cam: FloatArray, truths: Sequence[TruthBoxes], max_dist: float = 1.0,
    ) -> None:
        """:meth:`add_frame_heading` for F frames in order, each stage once for all of them:
        t (F,) s, the frames' detections p_W and sizes ((n_f, 3) each, m), their heading frames
        R_W_H (F, 3, 3) with origins p_W_cam (F, 3) m, and their true boxes.

        The detections and true boxes of a frame are matched as by :func:`match` (pairs closer
        than ``max_dist``; frames where a detection or a box has more than one such partner go
        to the solver one by one)."""
        dets = [np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in p_W]
        n_d = np.array([len(p) for p in dets], dtype=np.int64)
        n_t = np.array([len(tb) for tb in truths], dtype=np.int64)
        if not (n_d.sum() and n_t.sum()):
            return
        R = np.asarray(R_W_H, dtype=np.float64).reshape(-1, 3, 3)
        o = np.asarray(p_W_cam, dtype=np.float64).reshape(-1, 3)
        frames = np.arange(len(n_d))
        f_d, f_t = np.repeat(frames, n_d), np.repeat(frames, n_t)
        p_H = np.einsum("ni,nij->nj", np.concatenate(dets) - o[f_d], R[f_d])
        sz = np.concatenate([np.asarray(x).reshape(-1, 3) for x in size])
        q_H = np.einsum("ni,nij->nj", np.concatenate([tb.p_W for tb in truths]) - o[f_t], R[f_t])
        # every (detection, true box) pair of a frame: detection i, box j
        d0, t0 = np.cumsum(n_d) - n_d, np.cumsum(n_t) - n_t
        per = n_t[f_d]  # pairs of each detection
        i = np.repeat(np.arange(len(f_d)), per)
        j = np.repeat(t0[f_d], per) + (np.arange(int(per.sum())) - np.repeat(np.cumsum(per) - per, per))
        diff = p_H[i, :2] - q_H[j, :2]
        dist = np.sqrt(np.add.reduce(diff * diff, axis=-1))  # as _match_indices
        ok = dist <= max_dist
        i, j = i[ok], j[ok]
        # frames where some detection or box has several partners need the solver
        multi = (np.bincount(i, minlength=len(f_d)) > 1)[i] | (np.bincount(j, minlength=len(f_t)) > 1)[j]
        solve = np.unique(f_d[i[multi]])
        if len(solve):
            keep = ~np.isin(f_d[i], solve)
            parts_i, parts_j = [i[keep]], [j[keep]]
            for g in solve.tolist():
                a, b = _match_indices(p_H[d0[g] : d0[g] + n_d[g], :2], q_H[t0[g] : t0[g] + n_t[g], :2], max_dist)
                parts_i.append(a + d0[g])
                parts_j.append(b + t0[g])
            i, j = np.concatenate(parts_i), np.concatenate(parts_j)
            order = np.argsort(f_d[i], kind="stable")  # frames in order again
            i, j = i[order], j[order]
        if len(i) == 0:
            return
        f = f_d[i]
        est = cube_facades(p_H[i], sz[i])
        R_W_O = np.concatenate([tb.R_W_O for tb in truths])[j]
        R_H_O = np.einsum("nji,njk->nik", R[f], R_W_O)
        tru = box_facades(q_H[j], np.concatenate([tb.size for tb in truths])[j], R_H_O)
        ids = np.concatenate([tb.ids for tb in truths])[j]
        t_f = np.asarray(t, dtype=np.float64)[f]
        for oid in np.unique(ids).tolist():
            k = np.flatnonzero(ids == oid)
            self.t.setdefault(oid, []).extend(t_f[k].tolist())
            self.est.setdefault(oid, []).extend(est[k])
            self.true.setdefault(oid, []).extend(tru[k])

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
