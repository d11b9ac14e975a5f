"""Fast decoders of serialized payloads, read straight from the bytes with ``struct`` / numpy.

The generic decoder (rosbags, through :meth:`mavtool.io.log_base.Message.decode`) builds every
field of every message and compiles its deserialiser for each log opened; for the few
message types read in bulk these decoders take only the needed fields:

- :func:`pose_stamped_cdr`: geometry_msgs/PoseStamped (camera and mocap poses),
- :func:`cube_rows_cdr`: visualization_msgs/MarkerArray of CUBE markers (the obstacle truth;
  the ROS 2 Humble layout and the older Foxy/Galactic one),
- :func:`imu_layout_candidates` / :func:`decode_imu_block`: sensor_msgs/Imu in blocks, CDR or
  ROS 1 (the layout is fixed once the frame_id length is);
- :func:`odometry_layout_candidates` / :func:`decode_odometry_block`: nav_msgs/Odometry (the
  synthetic truth's IMU states) in blocks, the same way.

Each checks the layout it relies on and returns None (or no candidate) when the payload is
not such a message filling its bytes exactly: the caller then decodes it generically.
CDR here is little-endian XCDR1 with the 4-byte encapsulation header; alignment counts from
the byte after it. Stamps are header stamps; int ns where combined.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


# ---------------------------------------------------------------- geometry_msgs/PoseStamped
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
_STAMP = struct.Struct("<iII")  # header.stamp sec, nanosec; frame_id length (with its NUL)
_POSE = struct.Struct("<7d")  # position x, y, z; orientation x, y, z, w


def pose_stamped_cdr(raw: bytes) -> tuple[int, int, float, float, float, float, float, float, float] | None:
    """(sec, nanosec, x, y, z, qw, qx, qy, qz) of a little-endian CDR geometry_msgs/PoseStamped
    payload, read straight from the bytes (what :func:`mavtool.io.poses.pose_sample` gives of the
    decoded message, without the generic decoder's cost per message and per log).

    None when the payload is not such a message filling its bytes exactly (up to 3 bytes of
    final padding): the caller then decodes it generically.
    """
    if len(raw) < 16 or raw[0] != 0 or raw[1] != 1:
        return None
    sec, nsec, n = _STAMP.unpack_from(raw, 4)
    end_id = 16 + n
    if n < 1 or end_id > len(raw) or raw[end_id - 1] != 0:
        return None
    pos = end_id + (-(end_id - 4) % 8)  # doubles align to 8 from the start of the CDR data
    if not 0 <= len(raw) - (pos + _POSE.size) <= 3 or any(raw[pos + _POSE.size :]):
        return None
    x, y, z, qx, qy, qz, qw = _POSE.unpack_from(raw, pos)
    return sec, nsec, x, y, z, qw, qx, qy, qz


# ---------------------------------------------------------------- visualization_msgs/MarkerArray
# The obstacle truth is one MarkerArray per depth frame; its readers need only each marker's
# stamp, id, type, action, pose and scale. :func:`cube_rows_cdr` reads those and checks the
# rest of the layout.
_U32 = struct.Struct("<I")
_I32X3 = struct.Struct("<3i")
_TIME = struct.Struct("<iI")
_POSE_SCALE = struct.Struct("<10d")


class _Malformed(Exception):
    """The payload does not have the expected layout."""


class _CdrCursor:
    """Reads little-endian CDR (XCDR1) from a ROS 2 payload; alignment counts from the byte
    after the 4-byte encapsulation header."""

    __slots__ = ("buf", "end", "pos")

    def __init__(self, buf: bytes) -> None:
        self.buf = buf
        self.pos = 4
        self.end = len(buf)

    def align(self, n: int) -> None:
        self.pos += -(self.pos - 4) % n

    def take(self, n: int) -> int:
        """Start of the next ``n`` bytes (moves past them)."""
        p = self.pos
        if p + n > self.end:
            raise _Malformed
        self.pos = p + n
        return p

    def u32(self) -> int:
        self.align(4)
        return int(_U32.unpack_from(self.buf, self.take(4))[0])

    def string(self) -> None:
        n = self.u32()  # length including the terminating NUL
        if n < 1 or self.buf[self.take(n) + n - 1] != 0:
            raise _Malformed

    def boolean(self) -> None:
        if self.buf[self.take(1)] > 1:
            raise _Malformed

    def skip_seq(self, size: int, align: int) -> None:
        n = self.u32()
        if n:
            self.align(align)
            self.take(n * size)


def _marker_fields(c: _CdrCursor, full: bool) -> tuple[int, int, int, int, int, tuple[float, ...]]:
    """One visualization_msgs/Marker: (sec, nanosec, id, type, action, pose (7) + scale (3)).

    ``full``: the layout of ROS 2 Humble and later (texture, uv_coordinates, mesh_file); else
    the older one (Foxy, Galactic).
    """
    c.align(4)
    sec, nsec = _TIME.unpack_from(c.buf, c.take(8))
    c.string()  # header.frame_id
    c.string()  # ns
    c.align(4)
    mid, mtype, action = _I32X3.unpack_from(c.buf, c.take(12))
    c.align(8)
    pose_scale = _POSE_SCALE.unpack_from(c.buf, c.take(80))  # position, orientation xyzw, scale
    c.align(4)
    c.take(16 + 8)  # color (4 float32), lifetime (int32, uint32)
    c.boolean()  # frame_locked
    c.skip_seq(24, 8)  # points
    c.skip_seq(16, 4)  # colors
    if full:
        c.string()  # texture_resource
        c.align(4)
        c.take(8)  # texture.header.stamp
        c.string()  # texture.header.frame_id
        c.string()  # texture.format
        c.skip_seq(1, 1)  # texture.data
        c.skip_seq(8, 4)  # uv_coordinates
    c.string()  # text
    c.string()  # mesh_resource
    if full:
        c.string()  # mesh_file.filename
        c.skip_seq(1, 1)  # mesh_file.data
    c.boolean()  # mesh_use_embedded_materials
    return sec, nsec, mid, mtype, action, pose_scale


def cube_rows_cdr(raw: bytes) -> tuple[list[int], list[int], list[tuple[float, ...]]] | None:
    """From a CDR visualization_msgs/MarkerArray payload: every marker's header stamp (int ns),
    and the ids and rows (px, py, pz, qw, qx, qy, qz, sx, sy, sz) of its CUBE/ADD markers
    (positions and scales m, orientation quaternion w, x, y, z), in message order.

    None when the payload is not a little-endian CDR MarkerArray of a known layout that it
    fills exactly (up to 3 bytes of final padding): the caller then decodes it generically.
    """
    if len(raw) < 8 or raw[0] != 0 or raw[1] != 1:
        return None
    for full in (True, False):
        c = _CdrCursor(raw)
        stamps: list[int] = []
        ids: list[int] = []
        rows: list[tuple[float, ...]] = []
        try:
            for _ in range(c.u32()):
                sec, nsec, mid, mtype, action, ps = _marker_fields(c, full)
                stamps.append(sec * 1_000_000_000 + nsec)
                if mtype == 1 and action == 0:
                    ids.append(mid)
                    rows.append((ps[0], ps[1], ps[2], ps[6], ps[3], ps[4], ps[5], ps[7], ps[8], ps[9]))
        except (_Malformed, struct.error, IndexError):
            continue
        if c.end - c.pos <= 3 and not any(raw[c.pos :]):
            return stamps, ids, rows
    return None


# ---------------------------------------------------------------- sensor_msgs/Imu in blocks
#: float64 index of angular_velocity / linear_acceleration among Imu's 37 doubles
_GYRO_AT = 13
_ACCEL_AT = 25
_N_DOUBLES = 37


@dataclass(frozen=True)
class ImuLayout:
    """Fixed layout of one serialized sensor_msgs/Imu: family ('cdr' | 'ros1'), size and offset of the doubles, bytes."""

    family: str
    size: int
    doubles_at: int


def imu_layout_candidates(raw: bytes) -> list[ImuLayout]:
    """Fixed layouts consistent with the size of ``raw`` (CDR little-endian and ROS 1)."""
    out: list[ImuLayout] = []
    if len(raw) < 16:
        return out
    (n_str,) = struct.unpack_from("<I", raw, 12)
    # ROS 1: seq u32, sec u32, nsec u32, string (u32 length + bytes), 37 float64 packed
    k1 = 16 + n_str
    if len(raw) == k1 + 8 * _N_DOUBLES:
        out.append(ImuLayout("ros1", len(raw), k1))
    # CDR LE: 4-byte encapsulation, sec i32, nsec u32, string (u32 length incl. NUL), align 8
    if raw[:4] == b"\x00\x01\x00\x00":
        k2 = 16 + n_str
        k2 += (-(k2 - 4)) % 8
        if len(raw) == k2 + 8 * _N_DOUBLES:
            out.append(ImuLayout("cdr", len(raw), k2))
    return out


def decode_imu_block(raws: list[bytes], layout: ImuLayout) -> tuple[IntArray, FloatArray, FloatArray]:
    """(stamp ns (n,), linear_acceleration (n, 3) m/s^2, angular_velocity (n, 3) rad/s) of
    same-size payloads ``raws`` with ``layout``."""
    buf = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), layout.size)
    sec_dtype = "<i4" if layout.family == "cdr" else "<u4"
    sec = np.ascontiguousarray(buf[:, 4:8]).view(sec_dtype).ravel().astype(np.int64)
    nsec = np.ascontiguousarray(buf[:, 8:12]).view("<u4").ravel().astype(np.int64)
    d = np.ascontiguousarray(buf[:, layout.doubles_at :]).view("<f8")
    return sec * 1_000_000_000 + nsec, d[:, _ACCEL_AT : _ACCEL_AT + 3], d[:, _GYRO_AT : _GYRO_AT + 3]


# ---------------------------------------------------------------- nav_msgs/Odometry
# header, child_frame_id, then 85 float64: pose (position 3, orientation xyzw 4), its covariance
# 36, twist (linear 3, angular 3), its covariance 36; fixed once both frame ids' lengths are.
_ODOM_DOUBLES = 85
_ODOM_LINEAR_AT = 43


def odometry_layout_candidates(raw: bytes) -> list[ImuLayout]:
    """Fixed layouts of a nav_msgs/Odometry payload consistent with the size of ``raw`` (CDR
    little-endian and ROS 1); the layout's ``doubles_at`` is where the 85 doubles start."""
    out: list[ImuLayout] = []
    if len(raw) < 20:
        return out
    (n1,) = struct.unpack_from("<I", raw, 12)
    # ROS 1: seq, sec, nsec, frame_id (u32 length + bytes), child_frame_id (same), doubles packed
    k = 16 + n1
    if k + 4 <= len(raw):
        (n2,) = struct.unpack_from("<I", raw, k)
        if len(raw) == k + 4 + n2 + 8 * _ODOM_DOUBLES:
            out.append(ImuLayout("ros1", len(raw), k + 4 + n2))
    # CDR LE: strings carry their NUL, the second length aligned to 4, the doubles to 8 (from byte 4)
    if raw[:4] == b"\x00\x01\x00\x00":
        k = 16 + n1
        k += (-(k - 4)) % 4
        if k + 4 <= len(raw):
            (n2,) = struct.unpack_from("<I", raw, k)
            k2 = k + 4 + n2
            k2 += (-(k2 - 4)) % 8
            if len(raw) == k2 + 8 * _ODOM_DOUBLES:
                out.append(ImuLayout("cdr", len(raw), k2))
    return out


def decode_odometry_block(raws: list[bytes], layout: ImuLayout) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """(stamp ns (n,), position (n, 3) m, orientation (n, 4) wxyz, twist.linear (n, 3)) of same-size
    nav_msgs/Odometry payloads ``raws`` with ``layout`` (covariances are not read)."""
    buf = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), layout.size)
    sec_dtype = "<i4" if layout.family == "cdr" else "<u4"
    sec = np.ascontiguousarray(buf[:, 4:8]).view(sec_dtype).ravel().astype(np.int64)
    nsec = np.ascontiguousarray(buf[:, 8:12]).view("<u4").ravel().astype(np.int64)
    d = np.ascontiguousarray(buf[:, layout.doubles_at :]).view("<f8")
    q_wxyz = d[:, [6, 3, 4, 5]]
    return sec * 1_000_000_000 + nsec, d[:, 0:3], q_wxyz, d[:, _ODOM_LINEAR_AT : _ODOM_LINEAR_AT + 3]
