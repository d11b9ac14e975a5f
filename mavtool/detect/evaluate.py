"""Evaluation against obstacle ground truth: facade errors (Fig. 5-7), tracking errors (Table 5-1).

Facades are taken in the camera's heading frame H (origin at the camera, x along its
horizontal forward direction, y left, z up): front x - l/2, back x + l/2, left y + w/2,
right y - w/2, top z + h/2, bottom z - h/2. A true box (centre, size, orientation)
gives its facades as the extremes of its eight corners in H, so a yawed true box is
handled exactly. Errors are signed, estimate minus truth, metres.

Detections and true boxes are matched per frame by one global assignment (Hungarian)
on the horizontal centre distance, gated at ``max_dist``; tracks are matched to true
obstacles on the 3-D distance with persistent correspondences (see :class:`TrackingErrors`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment

from mavtool.geometry import FloatArray, yaw_matrix
from mavtool.track.assignment import unique_pairs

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


@dataclass
class TrackingErrors:
    """Tracking comparison per true obstacle (Table 5-1): position and velocity errors.

    Correspondence (CLEAR-MOT style, Bernardin & Stiefelhagen 2008): in every frame the
    reported (confirmed) tracks are matched one-to-one to the true obstacles present. A
    track that was matched to an obstacle in an earlier frame keeps that obstacle while
    it is still reported and within ``keep_dist`` of it (so a coasting track that
    drifts off is charged its real error while it is reported, instead of silently
    dropping out at ``max_dist``); the remaining tracks and obstacles are matched by one
    global assignment on the 3-D centre distance gated at ``max_dist``.

    How the frames count, per true obstacle, over the depth frames where it exists in
    the truth (in view or not):

    * tracked: a track is associated with it. Its position and velocity errors are
      averaged over these frames, coasting frames (no detection that frame, e.g. the
      walker left the field of view or is hidden behind the other one) included.
    * missed: no track is associated (not yet confirmed, deleted, or not reported
      while out of view / occluded). A miss is not a position error: misses are
      counted, and ``tracked_fraction`` = tracked / frames present.
    * ``*_seen``: the tracked frames where the track was updated by a detection.
    * id switches: the obstacle's associated track id differs from the id it had when
      last tracked (misses in between do not reset it).

    Reported tracks associated with no obstacle are counted per frame in
    ``false_tracks`` (spurious or duplicate tracks).
    """

    max_dist: float = 1.0
    keep_dist: float = 2.0
    t: dict[int, list[float]] = field(default_factory=dict)
    track_id: dict[int, list[int]] = field(default_factory=dict)
    p_est: dict[int, list[FloatArray]] = field(default_factory=dict)
    v_est: dict[int, list[FloatArray]] = field(default_factory=dict)
    p_true: dict[int, list[FloatArray]] = field(default_factory=dict)
    v_true: dict[int, list[FloatArray]] = field(default_factory=dict)
    seen: dict[int, list[bool]] = field(default_factory=dict)
    present: dict[int, int] = field(default_factory=dict)
    false_tracks: list[int] = field(default_factory=list)
    _owner: dict[int, int] = field(default_factory=dict)

    def add_frame(
        self, t: float, ids: Sequence[int], p_W: FloatArray, v_W: FloatArray, truth: TruthBoxes,
        seen: Sequence[bool] | None = None,
    ) -> None:
        """Match the frame's reported tracks (ids, p_W (n, 3) m, v_W (n, 3) m/s) to the true
        obstacles and store the pairs. Call it for every evaluated frame, also when no
        track is reported (the obstacles present then count as missed).

        ``seen`` flags the tracks updated by a detection in this frame (the others coast).
        """
        if truth.v_W is None:
            raise ValueError("tracking evaluation needs true velocities")
        p = np.asarray(p_W, dtype=np.float64).reshape(-1, 3)
        v = np.asarray(v_W, dtype=np.float64).reshape(-1, 3)
        tid = np.asarray(ids, dtype=np.int64).reshape(-1)
        oids = [int(o) for o in truth.ids]
        for oid in oids:
            self.present[oid] = self.present.get(oid, 0) + 1
        pairs: list[tuple[int, int]] = []
        # continuing correspondences first
        col = {oid: j for j, oid in enumerate(oids)}
        used_t: set[int] = set()
        used_o: set[int] = set()
        for i, k in enumerate(tid.tolist()):
            owner = self._owner.get(k)
            if owner is None or owner not in col or owner in used_o:
                continue
            j = col[owner]
            d = p[i] - truth.p_W[j]
            if math.sqrt(d.dot(d)) <= self.keep_dist:  # = np.linalg.norm(d), without its overhead
                pairs.append((i, j))
                used_t.add(i)
                used_o.add(owner)
        free_t = np.array([i for i in range(len(p)) if i not in used_t], dtype=np.int64)
        free_o = np.array([j for j, oid in enumerate(oids) if oid not in used_o], dtype=np.int64)
        if len(free_t) and len(free_o):
            for a, b in match(p[free_t], truth.p_W[free_o], self.max_dist):
                pairs.append((int(free_t[a]), int(free_o[b])))
        self.false_tracks.append(len(p) - len(pairs))
        for i, j in pairs:
            oid = oids[j]
            self._owner[int(tid[i])] = oid
            self.t.setdefault(oid, []).append(t)
            self.track_id.setdefault(oid, []).append(int(tid[i]))
            self.p_est.setdefault(oid, []).append(p[i])
            self.v_est.setdefault(oid, []).append(v[i])
            self.p_true.setdefault(oid, []).append(truth.p_W[j])
            self.v_true.setdefault(oid, []).append(truth.v_W[j])
            self.seen.setdefault(oid, []).append(True if seen is None else bool(seen[i]))

    def summary(self) -> dict[str, dict[str, float | int | list[int]]]:
        """Per true obstacle (see the class docstring for how frames count):

        position_error m, velocity_error m/s (means over the tracked frames), their RMSEs,
        ``*_seen`` the same over the tracked frames with a detection, frames (tracked),
        frames_seen, frames_present, misses, tracked_fraction, id_switches, track_ids.
        Obstacles never tracked have NaN errors.
        """
        out: dict[str, dict[str, float | int | list[int]]] = {}
        nan = float("nan")
        for oid in sorted(set(self.present) | set(self.t)):
            present = self.present.get(oid, len(self.t.get(oid, [])))
            if oid in self.t:
                ep = np.linalg.norm(np.asarray(self.p_est[oid]) - np.asarray(self.p_true[oid]), axis=1)
                ev = np.linalg.norm(np.asarray(self.v_est[oid]) - np.asarray(self.v_true[oid]), axis=1)
                ids = np.asarray(self.track_id[oid])
                seen = np.asarray(self.seen[oid], dtype=bool)
            else:
                ep = ev = np.zeros(0)
                ids = np.zeros(0, dtype=np.int64)
                seen = np.zeros(0, dtype=bool)
            n = len(ep)
            out[str(oid)] = {
                "position_error": float(ep.mean()) if n else nan,
                "velocity_error": float(ev.mean()) if n else nan,
                "position_error_seen": float(ep[seen].mean()) if seen.any() else nan,
                "velocity_error_seen": float(ev[seen].mean()) if seen.any() else nan,
                "frames_seen": int(seen.sum()),
                "position_rmse": float(np.sqrt(np.mean(ep**2))) if n else nan,
                "velocity_rmse": float(np.sqrt(np.mean(ev**2))) if n else nan,
                "frames": n,
                "frames_present": int(present),
                "misses": int(present - n),
                "tracked_fraction": float(n / present) if present else nan,
                "id_switches": int(np.count_nonzero(ids[1:] != ids[:-1])),
                "track_ids": sorted({int(i) for i in ids}),
            }
        return out


class _FrameLike(Protocol):
    @property
    def t(self) -> float: ...
    @property
    def stamp_ns(self) -> int: ...
    @property
    def no_pose(self) -> bool: ...
    @property
    def tracks(self) -> Sequence[Any]: ...


def evaluate_tracking(
    frames: Sequence[_FrameLike], truth: dict[int, TruthBoxes], max_dist: float = 1.0, keep_dist: float = 2.0
) -> TrackingErrors:
    """:class:`TrackingErrors` over every frame with a pose and a truth sample (also the
    frames without any reported track, which count as misses for the obstacles present).

    ``frames`` carry t (s), stamp_ns, no_pose and the reported tracks (objects with id,
    p, v, last_seen); ``truth`` maps stamps (ns) to the true boxes with velocities.
    """
    te = TrackingErrors(max_dist=max_dist, keep_dist=keep_dist)
    for f in frames:
        tb = truth.get(f.stamp_ns)
        if tb is None or f.no_pose:
            continue
        tks = list(f.tracks)
        te.add_frame(
            f.t, [tk.id for tk in tks], np.array([tk.p for tk in tks]).reshape(-1, 3),
            np.array([tk.v for tk in tks]).reshape(-1, 3), tb, [tk.last_seen == f.t for tk in tks],
        )
    return te
