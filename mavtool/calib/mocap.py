"""Camera-mocap calibration (App. A-3, docs/methods.md §8): its parameters and the reading of a calibration log.

The calibration estimates T_M_C, the camera C in the MAV's marker frame M.
Pipeline (:func:`mavtool.calib.mocap_calibrate.calibrate_mocap`): the calibration pattern is found in every image of the
camera (:mod:`mavtool.calib.mocap_pattern`), PnP gives T_C_P; mocap gives the marker frame
T_W_M and the landmark frame T_W_L (three markers, :mod:`mavtool.calib.mocap_landmark`, or a
landmark rigid body), interpolated to each image stamp (linear position, slerp rotation).
With the known pattern placement T_L_P each accepted frame gives
``T_M_C = (T_W_M)^-1 T_W_L T_L_P (T_C_P)^-1``; frames with a high reprojection error or a
blurred pattern are rejected. Results (:mod:`mavtool.calib.mocap_estimate`): the online
estimate of Eq. A-5 on SE(3) with learning factor alpha and the robust batch mean with its
covariance (the calibration written to YAML / JSON). Where a depth topic is present, the
floor check of Fig. A-5 (:mod:`mavtool.calib.mocap_floor`).

Times: image header stamps and mocap header stamps, both in seconds; the images are taken
as stamped at their exposure (hardware-synchronised stamps or a known offset removed).
Reading the log is :func:`read_calib_inputs` (here); the computation
:func:`mavtool.calib.mocap_calibrate.estimate`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from mavtool.calib.mocap_floor import depth_points_C
from mavtool.calib.mocap_landmark import DegenerateLandmark, landmark_frame
from mavtool.calib.mocap_pattern import PatternSpec, detect, solve_pnp
from mavtool.calib.numerics import check_positions
from mavtool.camera import parse_camera_info
from mavtool.errors import BadInput, ParamError
from mavtool.geometry import FloatArray, se3
from mavtool.io.extrinsics import parse_transform, read_transform
from mavtool.io.textfile import check_utf8
from mavtool.lie import interpolate_poses
from mavtool.params import Params, params_from_yaml

CALIB_META = "mavtool.calib_target"
"""MCAP metadata record (key ``json``) a calibration log may carry: pattern, T_L_P, topics."""


@dataclass(frozen=True)
class CalibMocapParams(Params):
    """Parameters (thesis default alpha = 0.01; thresholds chosen here).

    alpha: learning factor of the online estimate (Eq. A-5), in (0, 1] (1: the last frame).
    max_reprojection_px: reject frames whose PnP reprojection RMS exceeds this (px; inf: never).
    max_edge_width_px: reject frames whose pattern edge width (:func:`mocap_pattern.edge_width_px`)
        exceeds this (px): motion blur (inf: never).
    huber_k: Huber threshold of the batch mean (in robust standard deviations, > 0).
    max_mocap_gap_s: a frame needs mocap samples on both sides within this gap (s).
    min_landmark_angle_deg: reject landmark markers closer to collinear than this (deg, below 90).
    floor_band_m: points within this of z = 0 after calibration count as floor (m).
    floor_max_frames: depth frames used for the floor check (evenly spaced).
    floor_stride: pixel stride of the floor check.
    floor_max_range_m: depth beyond this is ignored (m).
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "alpha": "(0, 1]",
        "max_reprojection_px": "(0, inf]",
        "max_edge_width_px": "(0, inf]",
        "huber_k": "> 0",
        "max_mocap_gap_s": "> 0",
        "min_landmark_angle_deg": "[0, 90)",
        "floor_band_m": "> 0",
        "floor_max_frames": ">= 1",
        "floor_stride": ">= 1",
        "floor_max_range_m": "> 0",
    }

    alpha: float = 0.01
    max_reprojection_px: float = 1.0
    max_edge_width_px: float = 5.0
    huber_k: float = 1.345
    max_mocap_gap_s: float = 0.05
    min_landmark_angle_deg: float = 20.0
    floor_band_m: float = 0.15
    floor_max_frames: int = 40
    floor_stride: int = 4
    floor_max_range_m: float = 5.0

    @classmethod
    def from_yaml(cls, path: str | Path) -> CalibMocapParams:
        """From a YAML file of these keys; BadInput for a file that is not UTF-8 YAML,
        ParamError naming the file and the key for a bad value."""
        return params_from_yaml(cls, path)


@dataclass(frozen=True)
class CalibTopics:
    """What to read. ``landmark_markers`` = (centre, right, top) position topics, or
    ``landmark_body`` a rigid body whose frame is L. ``depth`` None: no floor check."""

    image: str
    camera_info: str
    camera_body: str
    landmark_markers: tuple[str, str, str] | None = None
    landmark_body: str | None = None
    depth: str | None = None
    depth_info: str | None = None


@dataclass(frozen=True)
class FrameData:
    """Per-image measurements read from the log (n images)."""

    t: FloatArray
    """(n,) image stamps (s)."""
    found: NDArray[np.bool_]
    """(n,) bool: pattern detected and PnP solved."""
    T_C_P: FloatArray
    """(n, 4, 4) pattern in camera (identity where not found)."""
    reproj_rms_px: FloatArray
    edge_width_px: FloatArray
    errors_px: list[FloatArray]


@dataclass(frozen=True)
class CalibInputs:
    """Everything the estimate needs, read from one log."""

    path: Path
    topics: CalibTopics
    pattern: PatternSpec
    T_L_P: FloatArray
    K: FloatArray
    dist: FloatArray
    frames: FrameData
    t_mocap: FloatArray
    T_W_M: FloatArray
    t_landmark: FloatArray
    T_W_L: FloatArray
    """Landmark frame at the landmark stamps (from markers or body)."""
    depth_t: FloatArray = field(default_factory=lambda: np.zeros(0))
    depth_points_C: list[FloatArray] = field(default_factory=list)



def read_calib_meta(log: Any) -> dict[str, Any]:
    """The log's calibration-target metadata record (``{}`` when absent)."""
    rec = log.metadata().get(CALIB_META)
    if not rec or "json" not in rec:
        return {}
    try:
        data = json.loads(rec["json"])
    except json.JSONDecodeError as exc:
        raise BadInput(log.path, f"metadata record {CALIB_META} is not valid JSON") from exc
    return data if isinstance(data, dict) else {}


def read_transform_file(path: str | Path, key: str = "T_L_P") -> FloatArray:
    """A 4x4 transform from a YAML / JSON file: a matrix, or a mapping with ``key`` (a matrix,
    or a mapping with 'matrix'). BadInput for a file that is not UTF-8 text or holds no rigid transform."""
    check_utf8(path)
    return read_transform(path, (key,))


def _camera_info(log: Any, topic: str) -> tuple[FloatArray, FloatArray]:
    mtype = log.topics[topic].msgtype
    if mtype != "sensor_msgs/msg/CameraInfo":
        raise BadInput(log.path, f"type {mtype} is not sensor_msgs/msg/CameraInfo", topic)
    for m in log.messages([topic]):
        info = parse_camera_info(m.decode(), path=log.path, topic=topic)
        return info.K, info.D if info.D.size else np.zeros(5)
    raise BadInput(log.path, "camera_info topic has no messages", topic)


def _grey(img: np.ndarray) -> np.ndarray:
    if img.ndim == 3:
        import cv2

        code = cv2.COLOR_RGBA2GRAY if img.shape[2] == 4 else cv2.COLOR_RGB2GRAY
        img = cv2.cvtColor(img, code)
    if img.dtype != np.uint8:
        # NaN / inf pixels (float images) count as black; a scale that overflows saturates
        with np.errstate(all="ignore"):
            a = np.nan_to_num(img.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
            hi = float(np.percentile(a, 99.5)) or 1.0
            scaled = np.nan_to_num(a * (np.float64(255.0) / hi), nan=0.0, posinf=255.0, neginf=0.0)
        img = np.clip(scaled, 0, 255).astype(np.uint8)
    return img


def _detect_frames(
    log: Any, topic: str, pattern: PatternSpec, K: FloatArray, dist: FloatArray, show_progress: bool,
    covered: Callable[[float], bool] | None = None,
) -> FrameData:
    """Detect + PnP in every image; frames where ``covered(t)`` is False (no mocap) are not searched."""
    from mavtool.io.images import decode_image
    from mavtool.io.stamps import ns_to_s, stamp_ns
    from mavtool.progress import progress

    n_msgs = log.topics[topic].count
    t, found, T, rms, edge, errs = [], [], [], [], [], []
    for m in progress(log.messages([topic]), n_msgs, f"pattern {topic}", enabled=show_progress):
        msg = m.decode()
        img = _grey(decode_image(msg, path=log.path, topic=topic))
        if img.size == 0:
            raise BadInput(log.path, "empty image", topic)
        t.append(stamp_ns(msg.header))
        det = detect(img, pattern) if covered is None or covered(float(ns_to_s(t[-1]))) else None
        pnp = solve_pnp(det, K, dist) if det is not None else None
        if det is None or pnp is None:
            found.append(False)
            T.append(np.eye(4))
            rms.append(np.nan)
            edge.append(np.nan)
            errs.append(np.zeros(0))
            continue
        found.append(True)
        T.append(pnp.T_C_P)
        rms.append(pnp.rms_px)
        edge.append(det.sharpness_px)
        errs.append(pnp.errors_px)
    t_ns = np.asarray(t, dtype=np.int64)
    if t_ns.size == 0:
        raise BadInput(log.path, "image topic has no messages", topic)
    if np.any(np.diff(t_ns) < 0):
        i = int(np.argmax(np.diff(t_ns) < 0)) + 1
        raise BadInput(log.path, f"image header stamps go backwards at message index {i}", topic)
    return FrameData(np.asarray(ns_to_s(t_ns)), np.asarray(found), np.asarray(T), np.asarray(rms), np.asarray(edge), errs)


def _default_info_topic(log: Any, image_topic: str) -> str:
    cand = image_topic.rsplit("/", 1)[0] + "/camera_info"
    if cand in log.topics:
        return cand
    infos = log.topics_by_role("camera_info")
    if len(infos) == 1:
        return str(infos[0])
    raise BadInput(log.path, f"no camera_info beside the image topic (looked for {cand})", image_topic)


def resolve_topics(log: Any, meta: dict[str, Any], image: str | None, camera_body: str | None,
                   landmark: tuple[str, str, str] | None, landmark_body: str | None, depth: str | None) -> CalibTopics:
    """Topics from the options, else from the log's calibration metadata, else by role."""
    if image is None:
        image = meta.get("image_topic")
        if image is None:
            lefts = log.topics_by_role("infra_left") or log.topics_by_role("image")
            if not lefts:
                raise BadInput(log.path, "no image topic in the log", hint="give {image_topic}")
            image = lefts[0]
    if camera_body is None:
        camera_body = meta.get("camera_body")
        if camera_body is None:
            raise BadInput(log.path, "which mocap body carries the camera?", hint="give {camera_body} (a pose topic)")
    if landmark is None and landmark_body is None:
        if meta.get("landmark_markers"):
            lm = [str(x) for x in meta["landmark_markers"]]
            if len(lm) != 3:
                raise BadInput(log.path, f"metadata {CALIB_META}: landmark_markers needs 3 topics")
            landmark = (lm[0], lm[1], lm[2])
        elif meta.get("landmark_body"):
            landmark_body = meta["landmark_body"]
        else:
            raise BadInput(log.path, "no landmark", hint="give {landmark_markers} (CENTRE,RIGHT,TOP marker topics) or {landmark_body} (a pose topic)")
    if depth is None:
        depth = meta.get("depth_topic")
        if depth is None:
            depths = log.topics_by_role("depth")
            depth = depths[0] if depths else None
    elif depth == "none":
        depth = None
    for t in [image, camera_body, *(landmark or ()), landmark_body, depth]:
        if t is not None and t not in log.topics:
            raise BadInput(log.path, f"no such topic in the log (topics: {', '.join(log.topics)})", t)
    info = _default_info_topic(log, str(image))
    depth_info = None
    if depth is not None:
        cand = depth.rsplit("/", 1)[0] + "/camera_info"
        depth_info = cand if cand in log.topics else info
    return CalibTopics(str(image), info, str(camera_body), landmark, landmark_body, depth, depth_info)


def _read_depth(log: Any, topics: CalibTopics, params: CalibMocapParams) -> tuple[FloatArray, list[FloatArray]]:
    from mavtool.io.images import decode_image
    from mavtool.io.stamps import ns_to_s, stamp_ns

    assert topics.depth is not None and topics.depth_info is not None
    K, _ = _camera_info(log, topics.depth_info)
    n = log.topics[topics.depth].count
    keep = set(np.unique(np.linspace(0, max(n - 1, 0), min(n, params.floor_max_frames)).round().astype(int)).tolist())
    t, pts = [], []
    for i, m in enumerate(log.messages([topics.depth])):
        if i not in keep:
            continue
        msg = m.decode()
        d = decode_image(msg, depth_scale_m=0.001, path=log.path, topic=topics.depth)
        t.append(stamp_ns(msg.header))
        pts.append(depth_points_C(d, K, params.floor_stride, params.floor_max_range_m))
    return np.asarray(ns_to_s(np.asarray(t, dtype=np.int64))) if t else np.zeros(0), pts


def read_calib_inputs(
    path: str | Path,
    *,
    image_topic: str | None = None,
    camera_body: str | None = None,
    landmark_markers: tuple[str, str, str] | None = None,
    landmark_body: str | None = None,
    depth_topic: str | None = None,
    pattern: PatternSpec | None = None,
    T_L_P: FloatArray | None = None,
    params: CalibMocapParams = CalibMocapParams(),
    show_progress: bool = False,
) -> CalibInputs:
    """Read images (detect + PnP), camera_info, mocap and depth from a log.

    ``depth_topic='none'`` switches the floor check off. Pattern and T_L_P default to the
    log's ``mavtool.calib_target`` metadata.

    Raises:
        BadInput: missing topics / pattern / placement, bad camera_info, damaged log.
    """
    from mavtool.io.log import open_log
    from mavtool.io.poses import read_pose_topic

    p = Path(path)
    with open_log(p) as log:
        meta = read_calib_meta(log)
        topics = resolve_topics(log, meta, image_topic, camera_body, landmark_markers, landmark_body, depth_topic)
    if pattern is None:
        if "pattern" not in meta:
            raise BadInput(p, "no pattern", hint="give {pattern} (chessboard:COLSxROWS:SQUARE_M)")
        try:
            pattern = PatternSpec.parse(str(meta["pattern"]))
        except ParamError as exc:
            raise BadInput(p, f"metadata {CALIB_META}: {exc}") from exc
    if T_L_P is None:
        if "T_L_P" not in meta:
            raise BadInput(p, "pattern placement on the landmark unknown", hint="give {T_L_P} (the pattern in the landmark frame, 4x4)")
        T_L_P = parse_transform(meta["T_L_P"], f"{p} metadata {CALIB_META}", ())
    # mocap first: cheap, and a degenerate landmark or missing mocap fails before the image search
    cam = read_pose_topic(p, topics.camera_body)
    check_positions(p, topics.camera_body, cam.t, cam.p_W)
    t_l, T_W_L = _landmark(p, topics, params)
    gap = params.max_mocap_gap_s

    T_W_M = cam.T_W_X

    def covered(t: float) -> bool:
        ta = np.array([t])
        return bool(interpolate_poses(cam.t, T_W_M, ta, gap)[1][0] and interpolate_poses(t_l, T_W_L, ta, gap)[1][0])

    with open_log(p) as log:
        K, dist = _camera_info(log, topics.camera_info)
        frames = _detect_frames(log, topics.image, pattern, K, dist, show_progress, covered)
        depth_t: FloatArray = np.zeros(0)
        depth_pts: list[FloatArray] = []
        if topics.depth is not None and frames.found.any():
            depth_t, depth_pts = _read_depth(log, topics, params)
    return CalibInputs(p, topics, pattern, T_L_P, K, dist, frames, cam.t, T_W_M, t_l, T_W_L, depth_t, depth_pts)


def _landmark(p: Path, topics: CalibTopics, params: CalibMocapParams) -> tuple[FloatArray, FloatArray]:
    """Landmark stamps (s) and T_W_L (n, 4, 4), from the rigid body or the three markers."""
    from mavtool.io.poses import read_pose_topic

    if topics.landmark_body is not None:
        lm = read_pose_topic(p, topics.landmark_body)
        check_positions(p, topics.landmark_body, lm.t, lm.p_W)
        return lm.t, lm.T_W_X
    assert topics.landmark_markers is not None
    trajs = [read_pose_topic(p, t) for t in topics.landmark_markers]
    for tr, topic in zip(trajs, topics.landmark_markers, strict=True):
        check_positions(p, topic, tr.t, tr.p_W)
    t_l = trajs[0].t
    pos = [trajs[0].p_W]
    for tr, topic in zip(trajs[1:], topics.landmark_markers[1:], strict=True):
        T_i, ok = interpolate_poses(tr.t, se3(np.broadcast_to(np.eye(3), (len(tr), 3, 3)), tr.p_W), t_l, params.max_mocap_gap_s)
        if not ok.any():
            raise BadInput(p, "landmark marker has no samples at the centre marker's stamps", topic)
        pos.append(T_i[:, :3, 3])
        t_l, pos = t_l[ok], [q[ok] for q in pos]
    try:
        return t_l, landmark_frame(pos[0], pos[1], pos[2], params.min_landmark_angle_deg)
    except DegenerateLandmark as exc:
        raise BadInput(p, f"degenerate landmark: {exc}", ",".join(topics.landmark_markers)) from exc
