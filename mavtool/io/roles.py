"""What a topic is for mavtool: its role, from the message type first, then the topic name.

Roles: ``infra_left`` / ``infra_right`` (stereo infrared or left/right images), ``depth``,
``image`` (other images), ``camera_info``, ``imu`` (united accel + gyro), ``accel``,
``gyro``, ``mocap_pose`` (vrpn_client_ros / mocap_optitrack bodies), ``pose``,
``odometry``, ``cmd_vel``, ``twist``, ``tf``, ``tf_static``. ``None`` when not recognised.
Name hints follow realsense-ros (``/camera/infra1/image_rect_raw`` left,
``/camera/infra2/...`` right, ``/camera/depth/image_rect_raw``, ``/camera/accel/sample``,
``/camera/gyro/sample``, ``/camera/imu``).
"""

from __future__ import annotations

import re
from collections.abc import Collection, Mapping, Sequence
from typing import Any, Protocol

IMAGE_TYPES = frozenset({"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"})
POSE_TYPES = frozenset(
    {
        "geometry_msgs/msg/PoseStamped",
        "geometry_msgs/msg/PoseWithCovarianceStamped",
        "geometry_msgs/msg/TransformStamped",
    }
)
TWIST_TYPES = frozenset({"geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped"})
TF_TYPES = frozenset({"tf2_msgs/msg/TFMessage", "tf/msg/tfMessage"})

_MOCAP = re.compile(r"(^|/)(vrpn_client_node|vrpn_client_ros|mocap_node|mocap|optitrack|vicon|natnet)(/|_|$)", re.I)
_LEFT = re.compile(r"(infra1|infra_1|left|cam0|infrared1)(/|_|$)", re.I)
_RIGHT = re.compile(r"(infra2|infra_2|right|cam1|infrared2)(/|_|$)", re.I)
_DEPTH = re.compile(r"(^|/|_)depth(/|_|$)", re.I)


def normalize_msgtype(name: str) -> str:
    """ROS 2 style type names for every log kind: 'std_msgs/String' -> 'std_msgs/msg/String'."""
    parts = name.split("/")
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    return name


def topic_role(topic: str, msgtype: str) -> str | None:
    """The role of ``topic`` with (ROS 2 style) type ``msgtype``; None when not recognised."""
    t = normalize_msgtype(msgtype)
    name = topic.lower()
    if t in TF_TYPES:
        return "tf_static" if name.rstrip("/").endswith("tf_static") else "tf"
    if t in IMAGE_TYPES:
        if _DEPTH.search(name) and "infra" not in name:
            return "depth"
        if _LEFT.search(name):
            return "infra_left"
        if _RIGHT.search(name):
            return "infra_right"
        return "image"
    if t == "sensor_msgs/msg/CameraInfo":
        return "camera_info"
    if t == "sensor_msgs/msg/Imu":
        if re.search(r"(^|/)accel(/|$)", name):
            return "accel"
        if re.search(r"(^|/)gyro(/|$)", name):
            return "gyro"
        return "imu"
    if t == "nav_msgs/msg/Odometry":
        return "odometry"
    if t in POSE_TYPES:
        return "mocap_pose" if _MOCAP.search(name) else "pose"
    if t in TWIST_TYPES:
        return "cmd_vel" if "cmd_vel" in name or "cmd" in name.rsplit("/", 1)[-1] else "twist"
    return None


class _TopicIndex(Protocol):
    """What :func:`pick_topic` needs of a log (:class:`mavtool.io.log.Log` has it)."""

    @property
    def path(self) -> Any: ...

    @property
    def topics(self) -> Mapping[str, Any]: ...

    def topics_by_role(self, role: str) -> list[str]: ...


def pick_topic(
    log: _TopicIndex,
    roles: str | Sequence[str],
    given: str | None,
    *,
    param: str,
    what: str,
    types: Collection[str] | None = None,
    elsewhere: Sequence[str] = (),
) -> str:
    """``given``, checked, or else the log's one topic with one of ``roles``.

    ``given`` must be in the log, of one of ``types`` (ROS 2 style names; any type when None)
    and have messages. Without it exactly one topic may have the role. Every failure is a
    :class:`~mavtool.errors.BadInput` naming the log, the topic and what would fit, with the
    hint ``give {param}`` (``param``: the caller's keyword argument, spelt as an option by
    the command line). ``what`` names the kind of topic in the messages ("depth image");
    ``elsewhere`` are other topics worth listing when none has the role.
    """
    from mavtool.errors import BadInput

    wanted = (roles,) if isinstance(roles, str) else tuple(roles)
    cands = [t for r in wanted for t in log.topics_by_role(r)]
    hint = f"give {{{param}}}"
    listing = f"{what} topics in the log: {', '.join(cands)}" if cands else (
        f"{what} topics in the log: none" + (f"; other candidates: {', '.join(elsewhere)}" if elsewhere else ""))
    if given is None:
        if not cands:
            raise BadInput(log.path, f"no {what} topic found ({listing})", hint=hint)
        if len(cands) > 1:
            raise BadInput(log.path, f"several {what} topics ({', '.join(cands)})", hint=f"choose one with {{{param}}}")
        given = cands[0]
    else:
        if given not in log.topics:
            raise BadInput(log.path, f"no such topic in the log ({listing})", given, hint=hint)
        msgtype = normalize_msgtype(log.topics[given].msgtype or "")
        if types is not None and msgtype not in types:
            raise BadInput(log.path, f"type {msgtype or '(none)'} is not a {what} type ({' or '.join(sorted(types))}; "
                                     f"{listing})", given, hint=hint)
    if log.topics[given].count == 0:
        raise BadInput(log.path, f"{what} topic has no messages", given)
    return given
