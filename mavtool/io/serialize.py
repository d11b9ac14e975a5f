"""Serialising ROS messages: the typestores, ROS 1 twins of ROS 2 objects, fixed layouts in bulk.

Message objects are built with rosbags' ROS 2 Humble typestore (:data:`TYPESTORE`) and
serialised as little-endian CDR; a ROS 1 bag gets the ROS 1 serialisation of the object's
twin in the Noetic typestore (:data:`ROS1_TYPESTORE`, :func:`to_ros1`), or rosbags'
CDR -> ROS 1 conversion of CDR bytes (:func:`ros1_bytes`). Messages laid out as a header
and float64 fields (Imu, PoseStamped, AccelStamped, Odometry) are serialised for a whole
batch at once with numpy (:func:`fixed_layout_payloads`).
"""

from __future__ import annotations

import struct
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.msg import get_types_from_msg

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
"""The ROS 2 typestore every message is built with."""

ROS1_TYPESTORE = get_typestore(Stores.ROS1_NOETIC)
"""The ROS 1 typestore of the bags' connections and payloads (Noetic, plus tf2_msgs/TFMessage)."""
if "tf2_msgs/msg/TFMessage" not in ROS1_TYPESTORE.types:
    ROS1_TYPESTORE.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))


def to_ros1(obj: Any) -> Any:
    """The ROS 1 (Noetic typestore) twin of a ROS 2 message object: fields matched by name
    (case-insensitive: CameraInfo's d/D), fields ROS 1 lacks dropped, Header.seq = 0."""
    from dataclasses import fields

    cls: Any = ROS1_TYPESTORE.types[obj.__msgtype__]
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        src = f.name if hasattr(obj, f.name) else f.name.lower()
        if not hasattr(obj, src):
            kwargs[f.name] = 0  # Header.seq
            continue
        val = getattr(obj, src)
        if hasattr(val, "__msgtype__"):
            val = to_ros1(val)
        elif isinstance(val, list) and val and hasattr(val[0], "__msgtype__"):
            val = [to_ros1(v) for v in val]
        kwargs[f.name] = val
    return cls(**kwargs)


def cdr_bytes(msg: object, msgtype: str) -> Any:
    """The CDR serialisation of a ROS 2 message object of type ``msgtype`` (a numpy uint8 buffer)."""
    return TYPESTORE.serialize_cdr(msg, msgtype)


def ros1_bytes(msg: object | bytes | bytearray | memoryview, msgtype: str) -> Any:
    """The ROS 1 serialisation of a ROS 2 message object (through its twin, :func:`to_ros1`)
    or of CDR bytes (rosbags' ``cdr_to_ros1``: same-layout types only)."""
    if isinstance(msg, bytes | bytearray | memoryview):
        return TYPESTORE.cdr_to_ros1(msg, msgtype)  # type: ignore[arg-type]
    return ROS1_TYPESTORE.serialize_ros1(to_ros1(msg), msgtype)


# --------------------------------------------------------------------------------------
# fixed-layout messages: header + optional child_frame_id + float64 fields, vectorised
# --------------------------------------------------------------------------------------
def _cdr_str(s: str) -> bytes:
    b = s.encode() + b"\x00"
    return struct.pack("<I", len(b)) + b


def fixed_layout_payloads(
    family: Literal["cdr", "ros1"],
    stamp_ns: NDArray[np.int64],
    frame_id: str,
    values: NDArray[np.float64],
    child_frame_id: str | None = None,
) -> NDArray[np.uint8]:
    """(n, size) uint8 payloads of messages laid out as ``std_msgs/Header header``, optionally
    ``string child_frame_id``, then ``m`` float64 fields (Imu, PoseStamped, AccelStamped, Odometry).

    ``values`` (n, m) in the field order of the message definition. CDR: little-endian with
    the 4-byte encapsulation header and 8-byte alignment of doubles; ROS 1: packed, seq 0.
    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    n, m = values.shape
    sec = (stamp_ns // 1_000_000_000).astype("<i4")
    nsec = (stamp_ns % 1_000_000_000).astype("<u4")
    if family == "cdr":
        prefix = bytearray(b"\x00\x01\x00\x00") + b"\x00" * 8 + _cdr_str(frame_id)
        if child_frame_id is not None:
            prefix += b"\x00" * ((-(len(prefix) - 4)) % 4) + _cdr_str(child_frame_id)
        prefix += b"\x00" * ((-(len(prefix) - 4)) % 8)
        stamp_at = 4
    else:
        fid = frame_id.encode()
        prefix = bytearray(b"\x00" * 12) + struct.pack("<I", len(fid)) + fid
        if child_frame_id is not None:
            cid = child_frame_id.encode()
            prefix += struct.pack("<I", len(cid)) + cid
        stamp_at = 4
    k = len(prefix)
    out = np.empty((n, k + 8 * m), dtype=np.uint8)
    out[:, :k] = np.frombuffer(bytes(prefix), dtype=np.uint8)
    out[:, stamp_at : stamp_at + 4] = sec.view(np.uint8).reshape(n, 4)
    out[:, stamp_at + 4 : stamp_at + 8] = nsec.view(np.uint8).reshape(n, 4)
    out[:, k:] = np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(n, 8 * m)
    return out
