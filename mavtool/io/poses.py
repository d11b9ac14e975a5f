"""Pose trajectories from log topics: PoseStamped, PoseWithCovarianceStamped, TransformStamped,
Odometry, and chains through the TF tree (``/tf:parent.child``), in ROS 1, ROS 2 and MCAP logs.

Stamps are the messages' header stamps (not record times), as float64 seconds computed as
``sec + nanosec * 1e-9`` (the way evo does it, so that stamps agree to the last bit).
A trajectory ``T_P_C`` read from TF is the pose of the child frame C in the parent frame P.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray, matrix_to_quat_wxyz, quat_wxyz_to_matrix, se3, se3_inverse
from mavtool.io.bounds import MAX_ABS_POSITION_M
from mavtool.io.log import Log, is_log_path, open_log
from mavtool.io.roles import TF_TYPES
from mavtool.io.stamps import check_increasing
from mavtool.io.trajfile import MIN_QUATERNION_NORM
from mavtool.trajectory import Trajectory

#: what a decoded message of the wrong shape raises when its fields are read
_SHAPE_ERRORS = (AttributeError, TypeError, ValueError, OverflowError, IndexError)

#: message type -> attribute path from the message to (header, pose-like object)
POSE_TYPES: dict[str, str] = {
    "geometry_msgs/msg/PoseStamped": "pose",
    "geometry_msgs/msg/PoseWithCovarianceStamped": "pose.pose",
    "geometry_msgs/msg/TransformStamped": "transform",
    "nav_msgs/msg/Odometry": "pose.pose",
}


def parse_log_spec(spec: str) -> tuple[Path, str] | None:
    """Split 'flight.bag:/vrpn/pose' or 'run.mcap:/tf:world.base_link' into (log path, topic).

    The log part is the text before the first ':' whose prefix is an existing log file or
    ROS 2 bag folder (a ':' followed by '/' is tried first). None when ``spec`` is not a log spec.
    """
    candidates = [i for i in range(len(spec)) if spec.startswith(":/", i)]
    candidates += [i for i in range(len(spec)) if spec[i] == ":" and i not in candidates]
    for i in candidates:
        head, topic = spec[:i], spec[i + 1 :]
        if head and topic and is_log_path(head):
            return Path(head), topic
    return None


def _get(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


def _position_xyz(p: Any) -> tuple[float, float, float]:
    # Pose has .position (x, y, z), Transform has .translation
    v = p.position if hasattr(p, "position") else p.translation
    return (v.x, v.y, v.z)


def _quat_wxyz(p: Any) -> tuple[float, float, float, float]:
    q = p.orientation if hasattr(p, "orientation") else p.rotation
    return (q.w, q.x, q.y, q.z)


def _stamp_parts(header: Any) -> tuple[int, int]:
    s = header.stamp
    if hasattr(s, "nanosec"):
        return int(s.sec), int(s.nanosec)
    return int(s.secs), int(s.nsecs)


def _seconds(sec: np.ndarray, nsec: np.ndarray) -> FloatArray:
    """sec + nanosec * 1e-9 in float64, elementwise (the same IEEE operations as evo)."""
    return sec.astype(np.float64) + nsec.astype(np.float64) * 1e-9


def _check_values(path: Path, topic: str, p: FloatArray, q: FloatArray) -> None:
    """Finite positions within MAX_ABS_POSITION_M of the origin and finite quaternions of norm at least
    MIN_QUATERNION_NORM (the same promises as a trajectory file's)."""
    bad = ~(np.isfinite(p).all(axis=1) & np.isfinite(q).all(axis=1))
    if bad.any():
        raise BadInput(path, f"NaN or infinite pose at message index {int(np.argmax(bad))}", topic)
    far = ~(np.abs(p) <= MAX_ABS_POSITION_M).all(axis=1)
    if far.any():
        k = int(np.argmax(far))
        raise BadInput(path, f"position {p[k].tolist()} at message index {k} is not metres near the origin "
                             f"(|coordinate| > {MAX_ABS_POSITION_M:g} m)", topic)
    with np.errstate(over="ignore"):
        norm = np.linalg.norm(q, axis=1)
    zero = ~((norm >= MIN_QUATERNION_NORM) & np.isfinite(norm))
    if zero.any():
        k = int(np.argmax(zero))
        kind = "zero" if norm[k] < MIN_QUATERNION_NORM else "huge"
        raise BadInput(path, f"{kind} quaternion (norm {float(norm[k]):.3g}) at message index {k}", topic)


def _check(path: Path, topic: str, t_ns: np.ndarray, p: FloatArray, q: FloatArray) -> None:
    if len(t_ns) == 0:
        raise BadInput(path, "topic has no messages", topic)
    _check_values(path, topic, p, q)
    check_increasing(path, topic, t_ns)


def read_pose_topic(log_path: str | Path, topic: str, *, name: str | None = None) -> Trajectory:
    """The trajectory of a pose topic, or of a TF chain given as '/tf:parent.child'.

    Args:
        log_path: ROS 1 bag, ROS 2 bag (folder / .db3 / .mcap) or MCAP file.
        topic: a PoseStamped / PoseWithCovarianceStamped / TransformStamped / Odometry
            topic, or '<tf topic>:parent.child' for the pose of frame child in frame parent.
        name: trajectory name (default: the topic).

    Raises:
        BadInput: missing topic, wrong type, empty topic, NaN, stamps going backwards.
    """
    path = Path(log_path)
    with open_log(path) as log:
        return read_pose_log(log, topic, name=name)


def read_pose_log(log: Log, topic: str, *, name: str | None = None) -> Trajectory:
    """:func:`read_pose_topic` on an open log."""
    tf = _split_tf_spec(log, topic)
    if tf is not None:
        return read_tf_chain(log, tf[0], tf[1], tf[2], name=name or topic)
    return _read_pose_messages(log, topic, name or topic)


def _split_tf_spec(log: Log, topic: str) -> tuple[str, str, str] | None:
    if topic in log.topics or ":" not in topic:
        return None
    tf_topic, frames = topic.split(":", 1)
    if tf_topic not in log.topics:
        raise BadInput(log.path, f"no such TF topic in the log (topics: {', '.join(log.topics) or 'none'})", tf_topic)
    if log.topics[tf_topic].msgtype not in TF_TYPES:
        raise BadInput(log.path, f"not a TF topic (type {log.topics[tf_topic].msgtype})", tf_topic)
    if "." not in frames:
        raise BadInput(log.path, f"TF spec must be '{tf_topic}:parent.child', got {frames!r}", tf_topic)
    parent, child = frames.split(".", 1)
    return tf_topic, parent, child


def pose_field(log: Log, topic: str) -> str:
    """The attribute path of the pose in messages of the pose topic ``topic``; BadInput otherwise."""
    if topic not in log.topics:
        raise BadInput(log.path, f"no such topic in the log (topics: {', '.join(log.topics) or 'none'})", topic)
    msgtype = log.topics[topic].msgtype
    if msgtype not in POSE_TYPES:
        supported = ", ".join(sorted(POSE_TYPES))
        raise BadInput(log.path, f"type {msgtype} is not a pose type ({supported}, or a TF chain topic:parent.child)", topic)
    return POSE_TYPES[msgtype]


def pose_sample(
    msg: Any, attr: str, *, path: Any = None, topic: str | None = None
) -> tuple[int, int, float, float, float, float, float, float, float]:
    """(sec, nanosec, x, y, z, qw, qx, qy, qz) of a decoded pose message (header stamp).

    Raises:
        BadInput: the message lacks the fields of a pose message (naming ``path`` and ``topic``).
    """
    try:
        pose = _get(msg, attr)
        sec, nsec = _stamp_parts(msg.header)
        x, y, z = _floats(_position_xyz(pose))
        qw, qx, qy, qz = _floats(_quat_wxyz(pose))
    except _SHAPE_ERRORS as exc:
        raise _shape_error(path, topic, msg, exc) from exc
    return (sec, nsec, x, y, z, qw, qx, qy, qz)


def _floats(values: tuple[Any, ...]) -> tuple[float, ...]:
    return tuple(float(v) for v in values)


def _shape_error(path: Any, topic: str | None, msg: Any, exc: BaseException) -> BadInput:
    kind = getattr(msg, "__msgtype__", type(msg).__name__)
    return BadInput(path, f"message of type {kind} does not have the pose fields expected ({type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:120]})", topic)


def _stamps_ns(path: Path, topic: str, sec_list: list[int], nsec_list: list[int]) -> tuple[np.ndarray, ...]:
    """int64 arrays of sec, nanosec and their sum in ns; BadInput for stamps beyond int64 nanoseconds."""
    try:
        sec = np.array(sec_list, dtype=np.int64)
        nsec = np.array(nsec_list, dtype=np.int64)
    except OverflowError as exc:
        raise BadInput(path, "header stamp beyond the int64 nanosecond range", topic) from exc
    far = ~((np.abs(sec) < 9_000_000_000) & (np.abs(nsec) < 1_000_000_000_000))
    if far.any():
        raise BadInput(path, f"header stamp beyond the int64 nanosecond range at message index {int(np.argmax(far))} "
                             f"({int(sec[far][0])} s, {int(nsec[far][0])} ns)", topic)
    return sec, nsec, sec * 1_000_000_000 + nsec


def _read_pose_messages(log: Log, topic: str, name: str) -> Trajectory:
    attr = pose_field(log, topic)
    rows = [pose_sample(m.decode(), attr, path=log.path, topic=topic) for m in log.messages([topic])]
    if not rows:
        raise BadInput(log.path, "topic has no messages", topic)
    sec, nsec, t_ns = _stamps_ns(log.path, topic, [r[0] for r in rows], [r[1] for r in rows])
    vals = np.array([r[2:] for r in rows], dtype=np.float64)
    p, q = vals[:, :3], vals[:, 3:]
    _check(log.path, topic, t_ns, p, q)
    return Trajectory(_seconds(sec, nsec), p.copy(), q.copy(), name)


# ---------------------------------------------------------------------------------- TF


@dataclass(frozen=True)
class _Edge:
    """Transforms T_parent_child of one TF link at int-ns stamps (sorted)."""

    parent: str
    child: str
    t_ns: np.ndarray
    sec: np.ndarray
    nsec: np.ndarray
    p: FloatArray
    q: FloatArray
    static: bool


def _frame(name: str) -> str:
    return name.lstrip("/")


def _collect_tf(log: Log, topics: Iterable[str], static: bool) -> dict[tuple[str, str], list[tuple]]:
    out: dict[tuple[str, str], list[tuple]] = {}
    for m in log.messages(list(topics)):
        msg = m.decode()
        try:
            for tr in msg.transforms:
                key = (_frame(str(tr.header.frame_id)), _frame(str(tr.child_frame_id)))
                sec, nsec = _stamp_parts(tr.header)
                row = (sec, nsec, *_floats(_position_xyz(tr.transform)), *_floats(_quat_wxyz(tr.transform)))
                out.setdefault(key, []).append(row)
        except _SHAPE_ERRORS as exc:
            raise _shape_error(log.path, m.topic, msg, exc) from exc
    return out


def _edges(log: Log, topic: str, rows: dict[tuple[str, str], list[tuple]], static: bool) -> dict[tuple[str, str], _Edge]:
    edges = {}
    for (parent, child), r in rows.items():
        a = np.array([x[2:] for x in r], dtype=np.float64)
        sec, nsec, t_ns = _stamps_ns(log.path, topic, [x[0] for x in r], [x[1] for x in r])
        edges[(parent, child)] = _Edge(parent, child, t_ns, sec, nsec, a[:, 0:3], a[:, 3:7], static)
    return edges


def _chain(edges: dict[tuple[str, str], _Edge], parent: str, child: str) -> list[tuple[_Edge, bool]]:
    """Links from parent to child as (edge, forward); forward means the edge maps child-ward."""
    nbrs: dict[str, list[tuple[str, _Edge, bool]]] = {}
    for (a, b), e in edges.items():
        nbrs.setdefault(a, []).append((b, e, True))
        nbrs.setdefault(b, []).append((a, e, False))
    prev: dict[str, tuple[str, _Edge, bool] | None] = {parent: None}
    todo = deque([parent])
    while todo:
        f = todo.popleft()
        if f == child:
            break
        for g, e, fwd in nbrs.get(f, []):
            if g not in prev:
                prev[g] = (f, e, fwd)
                todo.append(g)
    if child not in prev:
        return []
    links: list[tuple[_Edge, bool]] = []
    f = child
    while (step := prev[f]) is not None:
        links.append((step[1], step[2]))
        f = step[0]
    return links[::-1]


def _interp(e: _Edge, t_ns: np.ndarray) -> FloatArray:
    """T_parent_child of edge ``e`` at ``t_ns`` (within its span): linear position, slerp rotation."""
    from mavtool.lie import interpolate_poses

    if len(e.t_ns) == 1 or e.static:
        T = se3(quat_wxyz_to_matrix(e.q[-1]), e.p[-1])
        return np.broadcast_to(T, (len(t_ns), 4, 4)).copy()
    order = np.argsort(e.t_ns, kind="stable")
    ts, p, q = e.t_ns[order], e.p[order], e.q[order]
    keep = np.concatenate([np.diff(ts) > 0, [True]])  # one transform per stamp (the last one)
    ts, p, q = ts[keep], p[keep], q[keep]
    if len(ts) == 1:
        return np.broadcast_to(se3(quat_wxyz_to_matrix(q[0]), p[0]), (len(t_ns), 4, 4)).copy()
    x = (ts - ts[0]).astype(np.float64)
    xi = np.clip((t_ns - ts[0]).astype(np.float64), x[0], x[-1])
    T, _ = interpolate_poses(x, se3(quat_wxyz_to_matrix(q), p), xi, np.inf)
    return T


def read_tf_chain(log: Log, tf_topic: str, parent: str, child: str, *, name: str = "") -> Trajectory:
    """Pose T_parent_child through the TF tree of ``tf_topic`` plus the static transforms.

    The stamps are those of the transforms of the last dynamic link of the chain (the one
    nearest the child); the other dynamic links are interpolated there (linear position,
    slerp rotation), and stamps outside their time span are dropped (tf2 would not
    extrapolate either). Static links come from every TF topic whose role is tf_static.
    """
    parent, child = _frame(parent), _frame(child)
    spec = f"{tf_topic}:{parent}.{child}"
    static_topics = [t for t in log.topics_by_role("tf_static") if t != tf_topic]
    dyn = _edges(log, tf_topic, _collect_tf(log, [tf_topic], static=False),
                 static=log.topics[tf_topic].role == "tf_static")
    stat = _edges(log, ", ".join(static_topics), _collect_tf(log, static_topics, static=True), static=True)
    edges = {**{k: v for k, v in stat.items() if k not in dyn}, **dyn}
    if parent == child:
        raise BadInput(log.path, "parent and child frame are the same", spec)
    links = _chain(edges, parent, child)
    if not links:
        frames = sorted({f for k in edges for f in k})
        raise BadInput(log.path, f"no TF chain from {parent!r} to {child!r} (frames: {', '.join(frames) or 'none'})", spec)
    dynamic = [i for i, (e, _) in enumerate(links) if not e.static]
    ref_edge = links[dynamic[-1]][0] if dynamic else links[-1][0]
    t_ns, sec, nsec = ref_edge.t_ns, ref_edge.sec, ref_edge.nsec
    for e, _ in links:
        _check_values(log.path, f"{spec} (link {e.parent} -> {e.child})", e.p, e.q)
    _check(log.path, spec, t_ns, ref_edge.p, ref_edge.q)
    if len(links) == 1 and links[0][1]:
        return Trajectory(_seconds(sec, nsec), ref_edge.p.copy(), ref_edge.q.copy(), name)
    keep = np.ones(len(t_ns), dtype=bool)
    for e, _ in links:
        if not e.static and e is not ref_edge:
            keep &= (t_ns >= e.t_ns.min()) & (t_ns <= e.t_ns.max())
    if not keep.any():
        raise BadInput(log.path, "the links of the TF chain do not overlap in time", spec)
    t_ns, sec, nsec = t_ns[keep], sec[keep], nsec[keep]
    T = np.broadcast_to(np.eye(4), (len(t_ns), 4, 4)).copy()
    for e, fwd in links:
        if e is ref_edge:
            T_link = se3(quat_wxyz_to_matrix(e.q[keep]), e.p[keep])
        else:
            T_link = _interp(e, t_ns)
        T = T @ (T_link if fwd else se3_inverse(T_link))
    traj = Trajectory.from_matrices(_seconds(sec, nsec), T, name=name)
    q = matrix_to_quat_wxyz(traj.R_W_X)
    _check_values(log.path, spec, traj.p_W, q)
    return Trajectory(traj.t, traj.p_W, q, name, True, traj.R_W_X)
