"""Where ``mavtool detect`` takes its inputs from in a log: the depth topic and its pixels,
the camera intrinsics, and the camera poses T_W_C (a pose topic of the log, or a trajectory
from a file or another log, with the camera's fixed pose T_X_C in the source's frame X).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.camera import D435I_DEPTH, PinholeCamera, parse_camera_info
from mavtool.detect.camera_poses import read_camera_extrinsic
from mavtool.detect.detector import DepthError, check_depth
from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.io.extrinsics import parse_transform
from mavtool.io.roles import IMAGE_TYPES, POSE_TYPES, pick_topic
from mavtool.perception.obstacle_truth import TRUTH_CAMERA

DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
#: words in a mocap topic that name the MAV's (the camera's) body
MAV_HINTS = ("mav", "bebop", "drone", "quad", "uav", "robot", "camera")


def image_topics(log: Any) -> list[str]:
    """The image topics of ``log`` (Image or CompressedImage), depth ones first."""
    images = [t for t, info in log.topics.items() if info.msgtype in IMAGE_TYPES]
    depth = set(log.topics_by_role("depth"))
    return [t for t in images if t in depth] + [t for t in images if t not in depth]


def pick_depth_topic(log: Any, depth_topic: str | None) -> str:
    """``depth_topic`` (checked: in the log, an image type, with messages) or the log's one
    depth topic (a raw Image one before CompressedImage ones); BadInput naming what would fit
    otherwise (:func:`mavtool.io.roles.pick_topic`)."""
    if depth_topic is None:
        raw = [t for t in log.topics_by_role("depth") if log.topics[t].msgtype.endswith("/Image")]
        if len(raw) == 1:
            depth_topic = raw[0]
    return pick_topic(log, "depth", depth_topic, param="depth_topic", what="depth image", types=IMAGE_TYPES,
                      elsewhere=image_topics(log))


def check_camera(camera: PinholeCamera, path: Path, source: str) -> PinholeCamera:
    """``camera`` unless its intrinsics cannot be used: a size below 1 px, a focal length that is
    not a positive finite number, a non-finite principal point or distortion (BadInput)."""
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
                raise BadInput(path, f"unreadable camera_info: {exc}", beside[0]) from exc
            return check_camera(cam, path, beside[0]), beside[0]
    cams = truth.get("cameras") if isinstance(truth, dict) else None
    if isinstance(cams, dict) and "depth" in cams:
        c = cams["depth"]
        try:
            cam = PinholeCamera(int(c["width"]), int(c["height"]), float(c["fx"]), float(c["fy"]), float(c["cx"]),
                                float(c["cy"]))
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise BadInput(path, f"unreadable depth camera in the truth metadata: {type(exc).__name__} {exc}") from exc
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
    spec: str | None = None  # the ``pose`` of a trajectory: a file or LOG:TOPIC


def pick_poses(
    log: Any,
    path: Path,
    pose: str | None,
    camera_in_marker: str | None,
    truth: dict[str, Any] | None,
    load_file: Callable[[str], Any],
) -> PoseChoice:
    """Where the camera poses come from: ``pose`` None (the synthetic true camera pose, else the
    MAV's mocap topic), 'mocap:TOPIC', 'LOG:TOPIC' or a trajectory file; ``camera_in_marker``
    a file with T_M_C (T_X_C for a trajectory), else the truth metadata's T_M_C;
    ``load_file`` reads a trajectory spec."""
    extr = read_camera_extrinsic(camera_in_marker) if camera_in_marker else None

    def marker_extrinsic(topic: str) -> tuple[FloatArray, str]:
        if extr is not None:
            return extr, f"T_M_C from {camera_in_marker}"
        if truth and "T_M_C" in truth:
            return parse_transform(truth["T_M_C"], f"{path} truth metadata"), "T_M_C from the truth metadata"
        raise BadInput(path, "mocap poses need the camera in the marker frame (T_M_C)", topic,
                       hint="give {camera_in_marker}")

    if pose is None:
        if TRUTH_CAMERA in log.topics:
            check_pose_topic(log, path, TRUTH_CAMERA)
            return PoseChoice(TRUTH_CAMERA, np.eye(4), f"{TRUTH_CAMERA} (true camera pose)")
        mocap = log.topics_by_role("mocap_pose")
        mav = [t for t in mocap if any(h in t.lower() for h in MAV_HINTS)]
        cands = mav if len(mav) == 1 else mocap
        if len(cands) != 1:
            have = ", ".join(mocap) or "none"
            raise BadInput(path, f"cannot tell the camera's pose source (mocap topics: {have})", hint="give {pose}")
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


def depth_image(msg: Any, path: Path, topic: str, camera: PinholeCamera) -> np.ndarray:
    """Decoded depth pixels (uint16 or float32), checked against the camera; BadInput otherwise."""
    from mavtool.io.images import decode_image  # the image codecs, when a depth frame comes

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
        raise BadInput(path, f"{exc} (camera_info)", topic) from exc
    return img
