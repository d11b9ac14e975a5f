"""What a topic is for mavtool: its role, from the message type first, then the topic name.

Roles: ``infra_left`` / ``infra_right`` (stereo infrared or left/right images), ``depth``,
``image`` (other images), ``camera_info``, ``imu`` (united accel + gyro), ``accel``,
``gyro``, ``mocap_pose`` (vrpn_client_ros / mocap_optitrack bodies: a mocap node's name in the
topic, or mocap_optitrack's ``/<body>/pose`` naming: a geometry_msgs/PoseStamped topic of one
name level under the root at :data:`MOCAP_MIN_RATE_HZ` or more, see :func:`log_topic_role`), ``pose``,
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
#: mocap_optitrack publishes each rigid body's pose as /<body>/pose
_BODY_POSE = re.compile(r"^/?[^/]+/pose$")
#: a /<body>/pose topic is a mocap body from this rate on (Hz): OptiTrack streams at 100 Hz or more,
#: estimators (VIO, SLAM) publishing poses under that name at camera rates (<= 30 Hz) stay ``pose``
MOCAP_MIN_RATE_HZ = 60.0
#: the message types each role's topics have (a topic of these types but another role is a candidate)
ROLE_TYPES: Mapping[str, frozenset[str]] = {
    "mocap_pose": POSE_TYPES, "pose": POSE_TYPES, "cmd_vel": TWIST_TYPES, "twist": TWIST_TYPES,
    "depth": IMAGE_TYPES, "image": IMAGE_TYPES, "infra_left": IMAGE_TYPES, "infra_right": IMAGE_TYPES,
    "imu": frozenset({"sensor_msgs/msg/Imu"}), "accel": frozenset({"sensor_msgs/msg/Imu"}),
    "gyro": frozenset({"sensor_msgs/msg/Imu"}),
}


def normalize_msgtype(name: str) -> str:
    """ROS 2 style type names for every log kind: 'std_msgs/String' -> 'std_msgs/msg/String'."""
    parts = name.split("/")
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    return name


def topic_role(topic: str, msgtype: str, rate_hz: float | None = None) -> str | None:
    """The role of ``topic`` with (ROS 2 style) type ``msgtype`` and mean rate ``rate_hz`` (Hz,
    None when unknown: then a ``/<body>/pose`` topic is ``pose``); None when not recognised."""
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
        if _MOCAP.search(name):
            return "mocap_pose"
        body = t == "geometry_msgs/msg/PoseStamped" and _BODY_POSE.match(topic) is not None
        return "mocap_pose" if body and rate_hz is not None and rate_hz >= MOCAP_MIN_RATE_HZ else "pose"
    if t in TWIST_TYPES:
        return "cmd_vel" if "cmd_vel" in name or "cmd" in name.rsplit("/", 1)[-1] else "twist"
    return None


def span_rate_hz(count: int, first_ns: int | None, last_ns: int | None) -> float | None:
    """Mean rate (Hz) of ``count`` messages from ``first_ns`` to ``last_ns`` (int ns); None with
    fewer than two messages or no span."""
    if count < 2 or first_ns is None or last_ns is None or last_ns <= first_ns:
        return None
    return float((count - 1) / ((last_ns - first_ns) * 1e-9))


def topic_rate_hz(info: Any) -> float | None:
    """Mean message rate (Hz) of a topic (``count``, ``first_ns``, ``last_ns`` as in
    :class:`~mavtool.io.log_base.TopicInfo`), :func:`span_rate_hz`."""
    return span_rate_hz(getattr(info, "count", 0), getattr(info, "first_ns", None), getattr(info, "last_ns", None))


def log_topic_role(name: str, info: Any) -> str | None:
    """The role of the log's topic ``name`` from its type and its rate (:func:`topic_rate_hz`): a
    ``/<body>/pose`` PoseStamped topic at :data:`MOCAP_MIN_RATE_HZ` or more is ``mocap_pose``."""
    return topic_role(name, normalize_msgtype(getattr(info, "msgtype", "") or ""), topic_rate_hz(info))


def role_topics(log: _TopicIndex, role: str) -> list[str]:
    """The log's topics with ``role`` (sorted): those its index gives (by name and type) and, for
    ``mocap_pose``, its ``pose`` topics that :func:`log_topic_role` finds to be mocap bodies."""
    found = set(log.topics_by_role(role))
    if role == "mocap_pose":
        found.update(t for t in log.topics_by_role("pose") if log_topic_role(t, log.topics[t]) == "mocap_pose")
    return sorted(found)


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
    """``given``, checked, or else the log's one topic with one of ``roles`` (:func:`role_topics`).

    ``given`` must be in the log, of one of ``types`` (ROS 2 style names; any type when None)
    and have messages. Without it exactly one topic may have the role. Every failure is a
    :class:`~mavtool.errors.BadInput` naming the log, the topic and what would fit, with the
    hint ``give {param}`` (``param``: the caller's keyword argument, spelt as an option by
    the command line). ``what`` names the kind of topic in the messages ("depth image");
    ``elsewhere`` are other topics worth listing when none has the role (default: the topics of
    ``types``, or of the roles' types :data:`ROLE_TYPES`, listed with their rates). When the log
    has no topic of those types at all the message says so and lists the log's topics.
    """
    from mavtool.errors import BadInput

    wanted = (roles,) if isinstance(roles, str) else tuple(roles)
    cands = [t for r in wanted for t in role_topics(log, r)]
    hint = f"give {{{param}}}"
    fitting = set(types) if types is not None else {m for r in wanted for m in ROLE_TYPES.get(r, ())}
    others = list(elsewhere) or [t for t, info in log.topics.items()
                                 if t not in cands and normalize_msgtype(info.msgtype or "") in fitting]
    listing = f"{what} topics in the log: {', '.join(cands)}" if cands else (
        f"{what} topics in the log: none" + (f"; other candidates: {', '.join(_rated(log, t) for t in others)}"
                                             if others else ""))
    if given is None:
        if not cands and not others and fitting:  # say what the log lacks, and all it has
            have = ", ".join(log.topics) or "none"
            raise BadInput(log.path, f"no {what} topic found: the log has no topic of type {' or '.join(sorted(fitting))} "
                                     f"(its topics: {have})", hint=hint)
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


def _rated(log: _TopicIndex, topic: str) -> str:
    """``topic`` with its type's name and rate ("/b/pose (PoseStamped, 120 Hz)") when known."""
    info = log.topics[topic]
    rate = topic_rate_hz(info)
    kind = (normalize_msgtype(getattr(info, "msgtype", "") or "").rsplit("/", 1)[-1]) or "?"
    return f"{topic} ({kind}" + (f", {rate:.3g} Hz)" if rate is not None else ")")
