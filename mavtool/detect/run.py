"""Detection and tracking over a whole log: the library function behind ``mavtool detect``.

Reads the depth topic (16UC1 mm or 32FC1 m), the camera intrinsics (camera_info, else
the synthetic truth metadata, else the D435i defaults of Table A-2), the camera poses
(see :mod:`mavtool.detect.poses`), and, when present, the obstacle ground truth
``/truth/obstacles`` (CUBE markers at every depth stamp). Frames are processed in
header-stamp order; a stamp going backwards or repeating is bad input, and so is a pose
source that covers none of the frames (one that covers only some is a warning in
:attr:`DetectionRun.warnings`).

Reading ahead: with ``prefetch`` (the default) the messages are read, decoded and every depth
frame's U-depth map made in a forked reader process (:func:`mavtool.io.forkread.forked`: the
frames' arrays come over in shared memory), or where there is no ``fork`` in a second thread
(:func:`mavtool.io.prefetch.prefetched`), ahead of the detection and tracking, with the same
results and errors as in one thread. The process is the default because record parsing and
deserialisation (rosbags) and the detection and tracking (many small numpy calls) are both
mostly Python: as two threads they take turns on the interpreter lock.

Per-frame overhead: frames whose pose is settled are processed in batches of
``BATCH_FRAMES`` (one pose interpolation and one batched detection per batch, the same
poses and detections as one by one; the tracker then steps through them in order); the
truth MarkerArrays and PoseStamped camera poses of ROS 2 logs are read straight from their
CDR payloads (:func:`mavtool.io.cdr.cube_rows_cdr`,
:func:`mavtool.io.cdr.pose_stamped_cdr`), with the generic decoder for anything else.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Generator, Iterable, Iterator
from contextlib import closing, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.camera import D435I_DEPTH, PinholeCamera, parse_camera_info
from mavtool.detect.budget import check_memory
from mavtool.detect.cubes import Cubes
from mavtool.detect.detector import DepthError, FrameDetections, check_depth, detect_maps
from mavtool.detect.evaluate import FacadeErrors, TrackingErrors, TruthBoxes, evaluate_tracking
from mavtool.detect.params import ObstacleParams
from mavtool.detect.poses import CameraPoses, StreamingCameraPoses, read_camera_extrinsic
from mavtool.detect.udepth import UDepth, udepth_map
from mavtool.errors import BadInput, UsageError
from mavtool.geometry import FloatArray, quat_wxyz_to_matrix, yaw_matrix
from mavtool.io import truth as io_truth
from mavtool.io.bounds import MAX_ABS_POSITION_M
from mavtool.io.cdr import POSE_STAMPED, cube_rows_cdr, pose_stamped_cdr
from mavtool.io.extrinsics import parse_transform
from mavtool.io.forkread import fork_available, forked
from mavtool.io.prefetch import AHEAD as PREFETCH_AHEAD
from mavtool.io.prefetch import prefetched
from mavtool.track.tracker import Track, Tracker

TRUTH_OBSTACLES = io_truth.OBSTACLES
#: depth frames held back at most while waiting for a later pose (2 s at 60 Hz)
MAX_PENDING_FRAMES = 120
#: frames whose poses are interpolated together (the per-call cost of the interpolation dominates)
BATCH_FRAMES = 32
#: shared slots of the forked reader: two batches and some lead (frames held back longer for a
#: late pose come over whole through the pipe)
READER_SLOTS = 2 * BATCH_FRAMES + 32
TRUTH_CAMERA = io_truth.CAMERA_POSE
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
MAV_HINTS = ("mav", "bebop", "drone", "quad", "uav", "robot", "camera")
#: largest obstacle edge of ``--obstacle-sizes``, m (a building; beyond the camera's range anyway)
MAX_OBSTACLE_M = 1000.0


@dataclass(frozen=True)
class FrameResult:
    """One depth frame: stamp (s, int ns), detections, reported tracks, flags, runtimes (ms)."""

    t: float
    stamp_ns: int
    cubes: Cubes
    tracks: list[Track]
    empty: bool
    no_pose: bool
    p_W_cam: FloatArray | None
    T_W_C: FloatArray | None
    yaw_cam: float
    detect_ms: float
    track_ms: float


@dataclass
class DetectionRun:
    """Everything ``mavtool detect`` computed for one log."""

    log: str
    depth_topic: str
    camera: PinholeCamera
    camera_source: str
    pose_source: str
    params: ObstacleParams
    frames: list[FrameResult] = field(default_factory=list)
    truth: dict[int, TruthBoxes] = field(default_factory=dict)
    facades: FacadeErrors | None = None
    tracking: TrackingErrors | None = None
    truth_source: str | None = None
    #: results that are defined but weak (a pose source covering part of the log), one line each
    warnings: list[str] = field(default_factory=list)

    @property
    def has_truth(self) -> bool:
        return bool(self.truth)

    def runtime_ms(self) -> dict[str, dict[str, float]]:
        """Per-frame runtime statistics of detection and tracking, ms."""
        out = {}
        for name in ("detect", "track"):
            x = np.array([getattr(f, f"{name}_ms") for f in self.frames if not f.no_pose])
            out[name] = runtime_stats(x)
        return out


def runtime_stats(x: FloatArray) -> dict[str, float]:
    if len(x) == 0:
        return {"n": 0.0}
    return {
        "n": float(len(x)),
        "mean": float(x.mean()),
        "median": float(np.median(x)),
        "p75": float(np.percentile(x, 75)),
        "p95": float(np.percentile(x, 95)),
        "max": float(x.max()),
    }


def truth_metadata(log: Any, path: Path) -> dict[str, Any] | None:
    """The synthetic generator's static truth (MCAP metadata or the sidecar JSON), if any."""
    return io_truth.read_truth(log, path)


def image_topics(log: Any) -> list[str]:
    """The image topics of ``log`` (Image or CompressedImage), depth ones first."""
    from mavtool.io.roles import IMAGE_TYPES

    images = [t for t, info in log.topics.items() if info.msgtype in IMAGE_TYPES]
    depth = set(log.topics_by_role("depth"))
    return [t for t in images if t in depth] + [t for t in images if t not in depth]


def pick_depth_topic(log: Any, path: Path, depth_topic: str | None) -> str:
    """``depth_topic`` (checked: in the log, an image type, with messages) or the log's one
    depth topic; BadInput naming what would fit otherwise."""
    from mavtool.io.roles import IMAGE_TYPES

    if depth_topic is not None:
        depth = log.topics_by_role("depth")
        have = f"depth topics in the log: {', '.join(depth)}" if depth else (
            f"image topics in the log: {', '.join(image_topics(log)) or 'none'}")
        if depth_topic not in log.topics:
            raise BadInput(path, f"no such topic in the log ({have})", depth_topic)
        msgtype = log.topics[depth_topic].msgtype
        if msgtype not in IMAGE_TYPES:
            fits = " or ".join(sorted(IMAGE_TYPES))
            raise BadInput(path, f"type {msgtype or '(none)'} is not a depth image type ({fits} with 16UC1 or "
                                 f"32FC1 depth; {have})", depth_topic)
        found = depth_topic
    else:
        cands = log.topics_by_role("depth")
        cands = [t for t in cands if log.topics[t].msgtype.endswith("/Image")] or cands
        if not cands:
            images = image_topics(log)
            hint = f"; image topics: {', '.join(images)}" if images else ""
            raise BadInput(path, f"no depth image topic found (give --depth-topic){hint}")
        if len(cands) > 1:
            raise BadInput(path, f"several depth topics ({', '.join(cands)}): give --depth-topic")
        found = str(cands[0])
    if log.topics[found].count == 0:
        raise BadInput(path, "depth topic has no messages", found)
    return found


def check_camera(camera: PinholeCamera, path: Path, source: str) -> PinholeCamera:
    """``camera`` unless its intrinsics cannot be used: a size below 1 px, a focal length that is
    not a positive finite number, a non-finite principal point or distortion (BadInput)."""
    import math

    problems = []
    if camera.width < 1 or camera.height < 1:
        problems.append(f"image size {camera.width}x{camera.height}")
    if not (math.isfinite(camera.fx) and camera.fx > 0 and math.isfinite(camera.fy) and camera.fy > 0):
        problems.append(f"focal length fx={camera.fx:g}, fy={camera.fy:g} (must be positive pixels)")
    if not (math.isfinite(camera.cx) and math.isfinite(camera.cy)):
        problems.append(f"principal point cx={camera.cx:g}, cy={camera.cy:g}")
    if not all(math.isfinite(k) for k in camera.distortion):
        problems.append(f"distortion {camera.distortion}")
    if problems:
        topic = source if source.startswith("/") else None
        where = "" if topic else f" ({source})"
        raise BadInput(path, f"unusable camera intrinsics{where}: {'; '.join(problems)}", topic)
    return camera


def pick_camera(log: Any, path: Path, depth_topic: str, truth: dict[str, Any] | None) -> tuple[PinholeCamera, str]:
    """Intrinsics from the camera_info beside the depth topic, the truth metadata, or defaults."""
    infos = log.topics_by_role("camera_info")
    ns = depth_topic.rsplit("/", 1)[0]
    beside = [t for t in infos if t.rsplit("/", 1)[0] == ns]
    if beside:
        for msg in log.messages([beside[0]]):
            try:
                cam = parse_camera_info(msg.decode(), lenient=True).pinhole()
            except (AttributeError, ValueError, TypeError, OverflowError) as exc:
                raise BadInput(path, f"unreadable camera_info: {exc}", beside[0]) from None
            return check_camera(cam, path, beside[0]), beside[0]
    cams = truth.get("cameras") if isinstance(truth, dict) else None
    if isinstance(cams, dict) and "depth" in cams:
        c = cams["depth"]
        try:
            cam = PinholeCamera(int(c["width"]), int(c["height"]), float(c["fx"]), float(c["fy"]), float(c["cx"]),
                                float(c["cy"]))
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise BadInput(path, f"unreadable depth camera in the truth metadata: {type(exc).__name__} {exc}") from None
        return check_camera(cam, path, "truth metadata"), "truth metadata"
    return D435I_DEPTH, "D435i defaults (Table A-2)"


@dataclass(frozen=True)
class PoseChoice:
    """Where the camera poses come from: a pose ``topic`` of the log itself (read in the same
    pass as the depth images), or a trajectory ``traj`` from a file or another log; in both
    cases T_W_C = T_W_X T_X_C."""

    topic: str | None
    T_X_C: FloatArray
    description: str
    traj: Any = None
    spec: str | None = None  # the --pose of a trajectory: a file or LOG:TOPIC


def pick_poses(
    log: Any,
    path: Path,
    pose: str | None,
    camera_in_marker: str | None,
    truth: dict[str, Any] | None,
    load_file: Callable[[str], Any],
) -> PoseChoice:
    """Resolve ``--pose`` (None, 'mocap:TOPIC', 'LOG:TOPIC' or a trajectory file)."""
    extr = read_camera_extrinsic(camera_in_marker) if camera_in_marker else None

    def marker_extrinsic(topic: str) -> tuple[FloatArray, str]:
        if extr is not None:
            return extr, f"T_M_C from {camera_in_marker}"
        if truth and "T_M_C" in truth:
            return parse_transform(truth["T_M_C"], f"{path} truth metadata"), "T_M_C from the truth metadata"
        raise BadInput(path, "mocap poses need the camera in the marker frame: give --camera-in-marker FILE", topic)

    if pose is None:
        if TRUTH_CAMERA in log.topics:
            check_pose_topic(log, path, TRUTH_CAMERA)
            return PoseChoice(TRUTH_CAMERA, np.eye(4), f"{TRUTH_CAMERA} (true camera pose)")
        mocap = log.topics_by_role("mocap_pose")
        mav = [t for t in mocap if any(h in t.lower() for h in MAV_HINTS)]
        cands = mav if len(mav) == 1 else mocap
        if len(cands) != 1:
            have = ", ".join(mocap) or "none"
            raise BadInput(path, f"cannot tell the camera's pose source (mocap topics: {have}): give --pose")
        check_pose_topic(log, path, cands[0])
        T, how = marker_extrinsic(cands[0])
        return PoseChoice(cands[0], T, f"mocap {cands[0]}, {how}")
    if pose.startswith("mocap:"):
        topic = pose[len("mocap:") :]
        check_pose_topic(log, path, topic)
        T, how = marker_extrinsic(topic)
        return PoseChoice(topic, T, f"mocap {topic}, {how}")
    traj = load_file(pose)
    if len(traj) == 0:
        raise BadInput(pose, "pose trajectory is empty")
    T = extr if extr is not None else np.eye(4)
    how = f"T_X_C from {camera_in_marker}" if extr is not None else "taken as the camera pose"
    return PoseChoice(None, T, f"{pose}, {how}", traj, pose)


def check_pose_topic(log: Any, path: Path, topic: str) -> None:
    """BadInput unless ``topic`` is in the log, of a pose type and has messages; the message
    names the types that would fit and the pose topics the log has."""
    from mavtool.io.roles import POSE_TYPES

    poses = [t for t, info in log.topics.items() if info.msgtype in POSE_TYPES]
    have = f"pose topics in the log: {', '.join(poses) or 'none'}"
    if topic not in log.topics:
        raise BadInput(path, f"no such topic in the log ({have})", topic)
    msgtype = log.topics[topic].msgtype
    if msgtype not in POSE_TYPES:
        raise BadInput(path, f"type {msgtype or '(none)'} is not a pose type ({', '.join(sorted(POSE_TYPES))}; "
                             f"{have})", topic)
    if log.topics[topic].count == 0:
        raise BadInput(path, "pose topic has no messages", topic)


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


def _truth_message(m: Any, cdr: bool) -> tuple[int, CubeRows]:
    """Stamp (ns: the earliest marker stamp, else the log time) and :func:`cube_rows` of one
    ``/truth/obstacles`` message; read straight from the payload when ``cdr`` and it has a
    known layout (:func:`mavtool.io.cdr.cube_rows_cdr`), else decoded."""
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


def read_ahead_mode(prefetch: bool | str, fork_safe_log: bool) -> str | None:
    """'process', 'thread' or None (no reading ahead) for ``run_detection``'s ``prefetch``.
    The reader process inherits the open log, so it needs a log that may cross a fork
    (``fork_safe_log``: :attr:`mavtool.io.log.Log.fork_safe`; sqlite3 storage is read ahead
    in a thread). By default (True) a caller running other Python threads (a worker pool, a
    notebook) also gets the thread: a fork copies whatever locks those threads hold."""
    import threading

    forkable = fork_available() and fork_safe_log
    if prefetch is True:
        return "process" if forkable and threading.active_count() == 1 else "thread"
    if prefetch is False:
        return None
    if prefetch not in ("process", "thread"):
        raise ValueError(f"prefetch must be True, False, 'process' or 'thread', not {prefetch!r}")
    if prefetch == "process" and not forkable:
        raise ValueError("prefetch='process' needs fork (Linux) and a log that is not sqlite3 storage")
    return prefetch


def depth_image(msg: Any, path: Path, topic: str, camera: PinholeCamera) -> np.ndarray:
    """Decoded depth pixels (uint16 or float32), checked against the camera; BadInput otherwise."""
    from mavtool.io.images import decode_image

    enc = str(getattr(msg, "encoding", ""))
    if hasattr(msg, "encoding") and enc not in DEPTH_ENCODINGS:
        raise BadInput(path, f"encoding {enc!r} is not a depth encoding (16UC1 millimetres or 32FC1 metres)", topic)
    img = decode_image(msg, path=path, topic=topic)
    if img.dtype == np.uint16 or img.dtype == np.float32:
        pass
    else:
        raise BadInput(path, f"depth image of dtype {img.dtype} (expected 16UC1 or 32FC1)", topic)
    try:
        check_depth(img, camera)
    except DepthError as exc:
        raise BadInput(path, f"{exc} (camera_info)", topic) from None
    return img


def run_detection(
    log_path: str | Path,
    params: ObstacleParams | None = None,
    depth_topic: str | None = None,
    pose: str | None = None,
    camera_in_marker: str | None = None,
    progress: Callable[[Iterable[Any], int], Iterator[Any]] | None = None,
    on_frame: Callable[[FrameResult, np.ndarray], None] | None = None,
    truth: str = "auto",
    obstacle_sizes: str | None = None,
    prefetch: bool | str = True,
) -> DetectionRun:
    """Detect and track obstacles over the depth frames of a log, and evaluate when truth exists.

    Args:
        log_path: ROS 1 bag, ROS 2 bag or MCAP.
        params: detection and tracking parameters (defaults: :class:`ObstacleParams`).
        depth_topic: default: the one topic with role 'depth'.
        pose: None (the synthetic true camera pose, else the MAV's mocap topic),
            'mocap:TOPIC', 'LOG:TOPIC' or a trajectory file.
        camera_in_marker: file with T_M_C (or T_X_C for a non-mocap pose source).
        progress: wraps the frame iterator (e.g. a progress bar); gets (iterable, length).
        on_frame: called with every processed frame and its depth pixels (--mcap-out).
        truth: obstacle ground truth: 'markers' (``/truth/obstacles``), 'mocap' (mocap
            bodies with known sizes, see :func:`mocap_truth`), 'none', or 'auto' (markers
            when the log has them, else mocap when sizes are known, else none).
        obstacle_sizes: YAML/JSON file mapping mocap topics (or body names) to sizes
            [l, w, h] m; default for synthetic logs: the truth metadata.
        prefetch: read and decode the messages (and make the depth frames' U-depth maps)
            ahead of the detection, in a forked process (``'process'``:
            :func:`mavtool.io.forkread.forked`) or a thread (``'thread'``:
            :func:`mavtool.io.prefetch.prefetched`); True: the process where ``fork``
            exists (Linux), the log is not sqlite3 storage and the caller runs no other
            thread (:func:`read_ahead_mode`), else the thread; False: in the calling thread.
            The same results and errors in every case.
    Raises:
        BadInput: unreadable log, missing topics, bad depth, time going backwards.
    """
    from mavtool.io.log import open_log, stamp_ns
    from mavtool.io.poses import pose_field, pose_sample
    from mavtool.io.trajsource import load_trajectory

    par = params or ObstacleParams()
    path = Path(log_path)
    with open_log(path) as log:
        truth_meta = truth_metadata(log, path)
        dtopic = pick_depth_topic(log, path, depth_topic)
        camera, cam_src = pick_camera(log, path, dtopic, truth_meta)
        mode = read_ahead_mode(prefetch, log.fork_safe)
        ahead = {"process": READER_SLOTS, "thread": PREFETCH_AHEAD}.get(mode or "", 0)
        check_memory(par.detect, camera, MAX_PENDING_FRAMES + BATCH_FRAMES + ahead, BATCH_FRAMES)
        choice = pick_poses(log, path, pose, camera_in_marker, truth_meta, lambda s: load_trajectory(s))
        poses: CameraPoses | StreamingCameraPoses
        streamed: StreamingCameraPoses | None = None
        if choice.topic is None:
            poses = CameraPoses(choice.traj, choice.T_X_C, choice.description)
        else:
            poses = streamed = StreamingCameraPoses(choice.T_X_C, choice.description)
            pose_attr = pose_field(log, choice.topic)
        run = DetectionRun(str(path), dtopic, camera, cam_src, choice.description, par)
        if truth not in ("auto", "markers", "mocap", "none"):
            raise ValueError(f"unknown truth source {truth!r}")
        use_markers = TRUTH_OBSTACLES in log.topics and truth in ("auto", "markers")
        if truth == "markers" and not use_markers:
            raise BadInput(path, "no obstacle ground truth in the log", TRUTH_OBSTACLES)
        bodies: dict[str, FloatArray] = {}
        if truth == "mocap" or (truth == "auto" and not use_markers):
            bodies = obstacle_bodies(log, path, obstacle_sizes, truth_meta, required=truth == "mocap")
        elif obstacle_sizes is not None:
            why = f"the ground truth is {TRUTH_OBSTACLES}" if use_markers else "--truth is none"
            run.warnings.append(f"{obstacle_sizes} is not used: {why} (mocap bodies are the truth with --truth mocap)")
        topics = [dtopic] + ([TRUTH_OBSTACLES] if use_markers else []) + ([choice.topic] if choice.topic else [])
        tracker = Tracker(par.track)
        last_ns: int | None = None
        # depth frames wait here until a pose at or after their stamp has been read
        pending: deque[PendingFrame] = deque()
        # frames whose pose is settled, processed in batches (one pose interpolation per batch)
        ready: list[PendingFrame] = []
        truth_rows: dict[int, CubeRows] = {}  # /truth/obstacles by stamp (ns), converted at the end

        def process_ready() -> None:
            for frame, img in _process_batch(ready, camera, poses, tracker, par):
                run.frames.append(frame)
                if on_frame is not None:
                    on_frame(frame, img)
            ready.clear()

        def flush(until_s: float) -> None:
            forced = False
            while pending and (pending[0].stamp_ns * 1e-9 <= until_s or len(pending) > MAX_PENDING_FRAMES):
                forced |= pending[0].stamp_ns * 1e-9 > until_s
                ready.append(pending.popleft())
            # a frame at or before the newest pose keeps its interpolated pose as more poses
            # arrive; one pushed out ahead of the poses takes the pose known now
            if forced or len(ready) >= BATCH_FRAMES:
                process_ready()

        # PoseStamped and MarkerArray payloads of ROS 2 logs are read straight from their bytes
        cdr = log.kind != "ros1"
        pose_cdr = cdr and choice.topic is not None and log.topics[choice.topic].msgtype == POSE_STAMPED

        def read(m: Any) -> tuple[str, Any, Any]:
            """One message, decoded (in the reader process or thread when reading ahead): ('truth',
            stamp ns, rows), ('pose', topic, (sec, nsec, x, y, z, qw, qx, qy, qz)) or ('depth',
            stamp ns, the frame with its U-depth map)."""
            if m.topic == TRUTH_OBSTACLES:
                return ("truth", *_truth_message(m, cdr))
            if streamed is not None and m.topic == choice.topic:
                sample = pose_stamped_cdr(m.raw) if pose_cdr else None
                return "pose", m.topic, sample if sample is not None else pose_sample(m.decode(), pose_attr)
            msg = m.decode()
            s_ns = stamp_ns(msg.header) if hasattr(msg, "header") else m.log_time_ns
            img = depth_image(msg, path, dtopic, camera)
            t0 = time.perf_counter()
            ud = udepth_map(img, par.detect)  # while the pixels are in cache
            return "depth", s_ns, PendingFrame(s_ns, img, ud, (time.perf_counter() - t0) * 1e3)

        source: Iterator[tuple[str, Any, Any]]
        if mode == "process":
            # a slot: the frame's pixels (at most 4 bytes each), pixel bins and U-map (int64), aligned
            pixels = camera.width * camera.height
            slot = 4 * pixels + 2 * pixels + 8 * par.detect.n_bins * camera.width + 3 * 64
            # frames ready while the reader has nothing new are processed at once, as a smaller
            # batch with the same results (the start of a log would otherwise be spent waiting
            # for 32 frames)
            source = forked(lambda: log.messages(topics), read, n_slots=READER_SLOTS, slot_bytes=slot,
                            on_idle=process_ready)
        elif mode == "thread":
            source = prefetched(log.messages(topics), read)
        else:
            source = map(read, log.messages(topics))
        stream: Iterable[tuple[str, Any, Any]] = source
        if progress is not None:
            stream = progress(stream, sum(log.topics[t].count for t in topics))
        with closing(source) if isinstance(source, Generator) else nullcontext():
            for kind, a, b in stream:
                if kind == "truth":
                    truth_rows[a] = b
                    continue
                if kind == "pose":
                    assert streamed is not None
                    sec, nsec, *v = b
                    if not np.isfinite(v).all() or not any(v[3:]):
                        raise BadInput(path, f"NaN, infinite or zero-quaternion pose at {sec}.{nsec:09d} s", a)
                    if not max(map(abs, v[:3])) <= MAX_ABS_POSITION_M or not max(map(abs, v[3:])) <= 1e6:
                        raise BadInput(path, f"pose at {sec}.{nsec:09d} s is not metres near the origin and a "
                                             f"quaternion (|position| > {MAX_ABS_POSITION_M:g} m or |q| > 1e6)", a)
                    t_pose = sec + nsec * 1e-9
                    if t_pose == streamed.last_t:
                        process_ready()  # this sample replaces the newest one the waiting frames may use
                    try:
                        streamed.add_pq(t_pose, v[:3], v[3:])
                    except ValueError as exc:
                        raise BadInput(path, str(exc), a) from None
                    flush(streamed.last_t)
                    continue
                s_ns = a
                if last_ns is not None and s_ns < last_ns:
                    raise BadInput(path, f"depth stamps go backwards ({(last_ns - s_ns) * 1e-9:.6f} s)", dtopic)
                if s_ns == last_ns:  # a recording fault (no camera makes two frames at one instant)
                    raise BadInput(path, f"two depth frames have the same stamp {s_ns * 1e-9:.6f} s "
                                         "(stamps must increase)", dtopic)
                last_ns = s_ns
                pending.append(b)
                flush(streamed.last_t if streamed is not None else np.inf)
        flush(np.inf)
        process_ready()
        run.truth = dict(zip(truth_rows, truth_boxes_many(list(truth_rows.values())), strict=True))
    check_pose_coverage(run, poses, choice, path)
    if bodies:
        run.truth = mocap_truth(path, bodies, np.array([f.stamp_ns for f in run.frames], dtype=np.int64))
        run.truth_source = "mocap bodies " + ", ".join(bodies)
    elif run.truth:
        run.truth = add_truth_velocities(run.truth)
        run.truth_source = TRUTH_OBSTACLES
    if run.truth:
        evaluate(run)
    return run


def check_pose_coverage(
    run: DetectionRun, poses: CameraPoses | StreamingCameraPoses, choice: PoseChoice, path: Path,
) -> None:
    """BadInput when the camera poses cover none of the run's depth frames; a warning in
    ``run.warnings`` when they cover only some (the others have no detections)."""
    n = len(run.frames)
    missing = sum(f.no_pose for f in run.frames)
    if n == 0 or missing == 0:
        return
    span = poses.span()
    depth = f"depth stamps {run.frames[0].t:.3f}..{run.frames[-1].t:.3f} s"
    have = f"poses {span[0]:.3f}..{span[1]:.3f} s" if span is not None else "no poses"
    if missing == n:
        where: str | Path = path if choice.topic is not None or choice.spec is None else choice.spec
        raise BadInput(where, f"the camera poses cover none of the {n} depth frames ({depth}, {have}); "
                              "the pose source must be on the log's clock", choice.topic)
    run.warnings.append(f"the camera poses ({choice.description}) cover {n - missing} of {n} depth frames "
                        f"({depth}, {have}): {missing} frames without pose have no detections")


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
        except (AttributeError, KeyError, TypeError):
            raise BadInput(path, "truth metadata: scene.obstacles must be a list of {name, size_m}") from None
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
        raise BadInput(path, "mocap ground truth needs the obstacle sizes (--obstacle-sizes FILE)")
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


@dataclass(frozen=True)
class PendingFrame:
    """A depth frame read and waiting for its pose: stamp (ns), pixels, U-depth map and the
    time its U-map took (ms, part of the frame's ``detect_ms``)."""

    stamp_ns: int
    img: np.ndarray
    ud: UDepth
    umap_ms: float


def _process_batch(
    frames: list[PendingFrame], camera: PinholeCamera, poses: CameraPoses | StreamingCameraPoses,
    tracker: Tracker, par: ObstacleParams,
) -> list[tuple[FrameResult, np.ndarray]]:
    """Detect and track in depth frames, in order, with their camera poses interpolated in one
    call and the frames with a pose detected in one
    :func:`~mavtool.detect.detector.detect_maps` call (each frame's ``detect_ms`` is its U-map's
    time plus the batch's time over its frames); returns each frame's result with its pixels."""
    if not frames:
        return []
    ts = [f.stamp_ns * 1e-9 for f in frames]
    T_all, ok = poses.at(np.array(ts))
    posed = [k for k in range(len(frames)) if ok[k]]
    t0 = time.perf_counter()
    dets = detect_maps([frames[k].ud for k in posed], camera, par.detect, [T_all[k] for k in posed])
    batch_ms = (time.perf_counter() - t0) * 1e3 / max(len(posed), 1)
    by_frame = dict(zip(posed, dets, strict=True))
    try:
        return [
            (_process(by_frame.get(k), f.stamp_ns, t, T_all[k] if ok[k] else None, tracker, f.umap_ms + batch_ms), f.img)
            for k, (f, t) in enumerate(zip(frames, ts, strict=True))
        ]
    except np.linalg.LinAlgError as exc:  # each parameter is in range, their combination is not
        raise UsageError(noise_problem(par, str(exc))) from None


def noise_problem(par: ObstacleParams, what: str) -> str:
    """The usage error of noise parameters that, though each is in range, make covariances the
    tracker cannot factorise in floating point (``what``: numpy's message)."""
    d, k = par.detect, par.track
    names = {"detect.sigma_p0": d.sigma_p0, "detect.sigma_s0": d.sigma_s0, "detect.disparity_sigma_px":
             d.disparity_sigma_px, "detect.baseline": d.baseline, "detect.centre_sigma": d.centre_sigma,
             "detect.edge_sigma": d.edge_sigma, "detect.occluded_depth_sigma": d.occluded_depth_sigma,
             "track.accel_psd": k.accel_psd, "track.size_psd": k.size_psd, "track.init_sigma_v": k.init_sigma_v}
    listed = ", ".join(f"{n} = {v:g}" for n, v in names.items())
    return (f"the tracker's covariances are not positive definite in floating point ({what}): the noise "
            f"parameters span too many orders of magnitude ({listed})")


def _process(
    det: FrameDetections | None, s_ns: int, t: float, T_W_C: FloatArray | None, tracker: Tracker, detect_ms: float,
) -> FrameResult:
    """Track one depth frame at ``t`` = s_ns 1e-9 s with its detections and camera pose
    (None: no pose, no detections)."""
    if T_W_C is None or det is None:
        return FrameResult(t, s_ns, Cubes.empty(), [], False, True, None, None, 0.0, 0.0, 0.0)
    t1 = time.perf_counter()
    c = det.cubes
    tracker.advance(t, c.p_W, c.size, c.cov_p_W, c.cov_s, c.yaw, p_W_cam=T_W_C[:3, 3], cov_ps=c.cov_ps)
    tracks = tracker.tracks(confirmed_only=True)
    t2 = time.perf_counter()
    R_W_B_x = T_W_C[:3, 2]  # camera forward (optical z) in W
    yaw = float(np.arctan2(R_W_B_x[1], R_W_B_x[0]))
    return FrameResult(
        t, s_ns, c, tracks, det.empty, False, T_W_C[:3, 3].copy(), T_W_C, yaw, detect_ms, (t2 - t1) * 1e3
    )


def evaluate(run: DetectionRun, max_dist: float = 1.0) -> None:
    """Facade errors of the detections and tracking errors of the reported tracks vs truth
    (frames without a reported track count as misses of the obstacles present)."""
    fe = FacadeErrors()
    frames = [
        f for f in run.frames
        if not f.no_pose and f.p_W_cam is not None and len(f.cubes) and f.stamp_ns in run.truth
    ]
    R_W_H = yaw_matrix(np.array([f.yaw_cam for f in frames], dtype=np.float64))  # heading frames, one call
    p_W_cam = np.array([f.p_W_cam for f in frames], dtype=np.float64).reshape(-1, 3)
    fe.add_frames(
        [f.t for f in frames], [f.cubes.p_W for f in frames], [f.cubes.size for f in frames], R_W_H, p_W_cam,
        [run.truth[f.stamp_ns] for f in frames], max_dist,
    )
    run.facades = fe
    run.tracking = evaluate_tracking(run.frames, run.truth, max_dist)
