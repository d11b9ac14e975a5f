"""Obstacle ground truth of a log: the true boxes from ``/truth/obstacles`` markers or from
mocap bodies of known size (the truth's topic names and static record: :mod:`mavtool.io.truth`).

True boxes are :class:`TruthBoxes` in the world frame W (metres, m/s) keyed by the depth
frame stamps (int ns).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray, quat_wxyz_to_matrix
from mavtool.io import truth as io_truth

TRUTH_OBSTACLES = io_truth.OBSTACLES
TRUTH_CAMERA = io_truth.CAMERA_POSE
#: largest obstacle edge of ``obstacle_sizes``, m (a building; beyond the camera's range anyway)
MAX_OBSTACLE_M = 1000.0


@dataclass(frozen=True)
class TruthBoxes:
    """True obstacles at one instant: ids (n,), centres p_W (n, 3) m, sizes (n, 3) m, R_W_O (n, 3, 3),
    velocities v_W (n, 3) m/s when known."""

    ids: np.ndarray
    p_W: FloatArray
    size: FloatArray
    R_W_O: FloatArray
    v_W: FloatArray | None = None

    def __len__(self) -> int:
        return len(self.ids)


def truth_metadata(log: Any, path: Path) -> dict[str, Any] | None:
    """The synthetic generator's static truth (MCAP metadata or the sidecar JSON), if any."""
    return io_truth.read_truth(log, path)


#: one CUBE marker: its id and (px, py, pz, qw, qx, qy, qz, sx, sy, sz)
CubeRows = tuple[list[int], list[tuple[float, ...]]]


def cube_rows(msg: Any) -> CubeRows:
    """Ids and (position m, orientation wxyz, scale m) of the CUBE/ADD markers of a decoded
    MarkerArray, in message order (see :func:`truth_boxes_many`)."""
    ids: list[int] = []
    rows: list[tuple[float, ...]] = []
    for m in msg.markers:
        if int(m.type) == 1 and int(m.action) == 0:
            p, q, s = m.pose.position, m.pose.orientation, m.scale
            ids.append(int(m.id))
            rows.append((p.x, p.y, p.z, q.w, q.x, q.y, q.z, s.x, s.y, s.z))
    return ids, rows


def truth_message(m: Any, cdr: bool) -> tuple[int, CubeRows]:
    """Stamp (ns: the earliest marker stamp, else the log time) and :func:`cube_rows` of one
    ``/truth/obstacles`` message; read straight from the payload when ``cdr`` and it has a
    known layout (:func:`mavtool.io.cdr.cube_rows_cdr`), else decoded."""
    from mavtool.io.cdr import cube_rows_cdr
    from mavtool.io.log import stamp_ns

    fast = cube_rows_cdr(m.raw) if cdr else None
    if fast is not None:
        stamps, ids, rows = fast
        return (min(stamps) if stamps else m.log_time_ns), (ids, rows)
    msg = m.decode()
    return min({stamp_ns(mk.header) for mk in msg.markers} or {m.log_time_ns}), cube_rows(msg)


def truth_boxes_many(items: list[CubeRows]) -> list[TruthBoxes]:
    """TruthBoxes (ids, centres, sizes, orientations) of many MarkerArrays' :func:`cube_rows`,
    with one quaternion conversion for all of them."""
    rows = np.array([r for _, rr in items for r in rr], dtype=np.float64).reshape(-1, 10)
    R = quat_wxyz_to_matrix(rows[:, 3:7]) if len(rows) else np.zeros((0, 3, 3))
    out = []
    a = 0
    for ids, rr in items:
        b = a + len(rr)
        out.append(TruthBoxes(np.array(ids, dtype=np.int64), rows[a:b, 0:3], rows[a:b, 7:10], R[a:b]))
        a = b
    return out


def truth_boxes(msg: Any) -> TruthBoxes:
    """CUBE markers of a decoded MarkerArray -> TruthBoxes (ids, centres, sizes, orientations)."""
    return truth_boxes_many([cube_rows(msg)])[0]


def add_truth_velocities(truth: dict[int, TruthBoxes]) -> dict[int, TruthBoxes]:
    """True velocities by central differences of each obstacle's centre over the stamps."""
    stamps = sorted(truth)
    track: dict[int, tuple[list[float], list[FloatArray]]] = {}
    for s in stamps:
        tb = truth[s]
        for i, oid in enumerate(tb.ids):
            tt, pp = track.setdefault(int(oid), ([], []))
            tt.append(s * 1e-9)
            pp.append(tb.p_W[i])
    vel: dict[int, dict[float, FloatArray]] = {}
    for oid, (tt, pp) in track.items():
        t = np.asarray(tt)
        p = np.asarray(pp)
        v = np.gradient(p, t, axis=0) if len(t) > 1 else np.zeros_like(p)
        vel[oid] = dict(zip(tt, v, strict=True))
    out = {}
    for s in stamps:
        tb = truth[s]
        v = np.array([vel[int(oid)][s * 1e-9] for oid in tb.ids]).reshape(-1, 3)
        out[s] = TruthBoxes(tb.ids, tb.p_W, tb.size, tb.R_W_O, v)
    return out


def obstacle_bodies(
    log: Any, path: Path, sizes_file: str | None, truth_meta: dict[str, Any] | None, required: bool
) -> dict[str, FloatArray]:
    """Mocap topics of obstacles with their sizes [l, w, h] (m).

    From ``sizes_file`` (mapping of topic or body name -> size), else from the synthetic
    truth metadata (obstacle names are the vrpn body names). Topics of the MAV are skipped.
    """
    from mavtool.params import load_yaml

    named: dict[str, Any] = {}
    if sizes_file is not None:
        named = load_yaml(sizes_file) or {}
        if not isinstance(named, dict):
            raise BadInput(sizes_file, "obstacle sizes must map mocap topics (or body names) to [l, w, h]")
    elif truth_meta is not None:
        try:
            for ob in truth_meta.get("scene", {}).get("obstacles", []):
                named[str(ob["name"])] = ob["size_m"]
        except (AttributeError, KeyError, TypeError) as exc:
            raise BadInput(path, "truth metadata: scene.obstacles must be a list of {name, size_m}") from exc
    out: dict[str, FloatArray] = {}
    mocap = log.topics_by_role("mocap_pose") + log.topics_by_role("pose")
    for key, size in named.items():
        topic = key if key in log.topics else next((t for t in mocap if f"/{key}/" in t + "/"), None)
        if topic is None:
            raise BadInput(sizes_file or path, f"no mocap topic for obstacle {key!r}")
        try:
            arr = np.asarray(size, dtype=np.float64)
        except (TypeError, ValueError):
            arr = np.zeros(0)
        if arr.shape != (3,) or not np.all((arr > 0) & (arr <= MAX_OBSTACLE_M)):
            raise BadInput(sizes_file or path, f"size of {key!r} must be three lengths [l, w, h] in (0, "
                                               f"{MAX_OBSTACLE_M:g}] m, not {size!r}"[:300])
        out[str(topic)] = arr
    if required and not out:
        raise BadInput(path, "mocap ground truth needs the obstacle sizes", hint="give {obstacle_sizes}")
    return out


def mocap_truth(path: Path, bodies: dict[str, FloatArray], stamps_ns: np.ndarray) -> dict[int, TruthBoxes]:
    """True boxes at the depth stamps from mocap bodies (body origin = box centre, box axes =
    body axes): positions interpolated linearly, velocities by central differences of the
    mocap positions, orientation of the nearest mocap sample. Ids are 1, 2, ... in topic order."""
    from mavtool.io.poses import read_pose_topic

    t = stamps_ns * 1e-9
    per: list[tuple[FloatArray, FloatArray, FloatArray, np.ndarray]] = []
    for topic in bodies:
        traj = read_pose_topic(path, topic)
        if len(traj) < 2:
            raise BadInput(path, "obstacle mocap topic has fewer than two poses", topic)
        p = np.stack([np.interp(t, traj.t, traj.p_W[:, i]) for i in range(3)], axis=-1)
        v_all = np.gradient(traj.p_W, traj.t, axis=0)
        v = np.stack([np.interp(t, traj.t, v_all[:, i]) for i in range(3)], axis=-1)
        near = np.clip(np.searchsorted(traj.t, t), 0, len(traj) - 1)
        inside = (t >= traj.t[0]) & (t <= traj.t[-1])
        per.append((p, v, traj.R_W_X[near], inside))
    out: dict[int, TruthBoxes] = {}
    sizes = list(bodies.values())
    for k, s_ns in enumerate(stamps_ns):
        ok = [i for i in range(len(per)) if per[i][3][k]]
        out[int(s_ns)] = TruthBoxes(
            np.array([i + 1 for i in ok], dtype=np.int64),
            np.array([per[i][0][k] for i in ok]).reshape(-1, 3),
            np.array([sizes[i] for i in ok]).reshape(-1, 3),
            np.array([per[i][2][k] for i in ok]).reshape(-1, 3, 3),
            np.array([per[i][1][k] for i in ok]).reshape(-1, 3),
        )
    return out
