"""visualization_msgs/MarkerArray of detections and tracks, and the ``--mcap-out`` writer.

Per depth frame the MCAP gets, at the depth stamp:
- ``/detect/depth``: the depth image (sensor_msgs/Image, frame ``camera_depth_optical_frame``),
- ``/tf``: T_W_C of that image (world -> camera_depth_optical_frame),
- ``/detect/markers``: ns ``detections`` CUBE per detection (blue), ns ``tracks`` SPHERE
  ellipsoid per track (semi-axes sqrt(3)/2 (l, w, h), yaw; orange), ns ``velocity``
  ARROW from the track centre along 1 s of its velocity, ns ``ids`` TEXT with the track
  id; a DELETEALL marker first so that old objects disappear.
Viewable in Foxglove's 3D panel (fixed frame ``world``).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.detect.cubes import Cubes
from mavtool.detect.ellipsoid import SQRT3_2
from mavtool.geometry import FloatArray, matrix_to_quat_wxyz
from mavtool.track.tracker import Track

WORLD = "world"
CAMERA_FRAME = "camera_depth_optical_frame"
DEPTH_TOPIC = "/detect/depth"
MARKER_TOPIC = "/detect/markers"
TF_TOPIC = "/tf"


def _types() -> Any:
    from mavtool.io.writer import TYPESTORE

    return TYPESTORE.types


def _header(T: Any, stamp_ns: int, frame: str) -> Any:
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)),
        frame_id=frame,
    )


def _marker(
    T: Any, stamp_ns: int, ns: str, mid: int, mtype: int, p: FloatArray, yaw: float, scale: FloatArray,
    rgba: tuple[float, float, float, float], action: int = 0, points: list[FloatArray] | None = None, text: str = "",
) -> Any:
    half = 0.5 * float(yaw)
    pts = [T["geometry_msgs/msg/Point"](x=float(q[0]), y=float(q[1]), z=float(q[2])) for q in (points or [])]
    return T["visualization_msgs/msg/Marker"](
        header=_header(T, stamp_ns, WORLD),
        ns=ns,
        id=int(mid),
        type=int(mtype),
        action=int(action),
        pose=T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(half)), w=float(np.cos(half))),
        ),
        scale=T["geometry_msgs/msg/Vector3"](x=float(scale[0]), y=float(scale[1]), z=float(scale[2])),
        color=T["std_msgs/msg/ColorRGBA"](r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
        frame_locked=False,
        points=pts,
        colors=[],
        texture_resource="",
        texture=T["sensor_msgs/msg/CompressedImage"](header=_header(T, 0, ""), format="", data=np.zeros(0, np.uint8)),
        uv_coordinates=[],
        text=text,
        mesh_resource="",
        mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False,
    )


def frame_markers(stamp_ns: int, cubes: Cubes, tracks: list[Track]) -> Any:
    """The MarkerArray of one frame (see the module docstring)."""
    T = _types()
    M = T["visualization_msgs/msg/Marker"]
    zero = np.zeros(3)
    out = [_marker(T, stamp_ns, "", 0, M.CUBE, zero, 0.0, np.ones(3), (0, 0, 0, 0), action=M.DELETEALL)]
    for i in range(len(cubes)):
        out.append(_marker(T, stamp_ns, "detections", i, M.CUBE, cubes.p_W[i], float(cubes.yaw[i]), cubes.size[i],
                           (0.2, 0.4, 1.0, 0.4)))
    for tk in tracks:
        out.append(_marker(T, stamp_ns, "tracks", tk.id, M.SPHERE, tk.p, tk.yaw, 2.0 * SQRT3_2 * tk.size,
                           (1.0, 0.6, 0.1, 0.35)))
        out.append(_marker(T, stamp_ns, "velocity", tk.id, M.ARROW, zero, 0.0, np.array([0.05, 0.1, 0.1]),
                           (1.0, 0.1, 0.1, 1.0), points=[tk.p, tk.p + tk.v]))
        out.append(_marker(T, stamp_ns, "ids", tk.id, M.TEXT_VIEW_FACING, tk.p + [0, 0, 0.6 * tk.size[2] + 0.2], 0.0,
                           np.array([0.2, 0.2, 0.2]), (1, 1, 1, 1), text=str(tk.id)))
    return T["visualization_msgs/msg/MarkerArray"](markers=out)


def camera_tf(stamp_ns: int, T_W_C: FloatArray) -> Any:
    T = _types()
    q = matrix_to_quat_wxyz(T_W_C[:3, :3])
    tf = T["geometry_msgs/msg/TransformStamped"](
        header=_header(T, stamp_ns, WORLD),
        child_frame_id=CAMERA_FRAME,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(T_W_C[0, 3]), y=float(T_W_C[1, 3]), z=float(T_W_C[2, 3])),
            rotation=T["geometry_msgs/msg/Quaternion"](x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])),
        ),
    )
    return T["tf2_msgs/msg/TFMessage"](transforms=[tf])


class MarkerLog:
    """Writes the ``--mcap-out`` file frame by frame (atomically, at :meth:`close`)."""

    def __init__(self, path: str | Path) -> None:
        from mavtool.io.writer import LogWriter

        self.writer = LogWriter(path, "mcap")
        self.writer.add_topic(DEPTH_TOPIC, "sensor_msgs/msg/Image")
        self.writer.add_topic(MARKER_TOPIC, "visualization_msgs/msg/MarkerArray")
        self.writer.add_topic(TF_TOPIC, "tf2_msgs/msg/TFMessage")

    def add(self, stamp_ns: int, depth: np.ndarray, T_W_C: FloatArray | None, cubes: Cubes, tracks: list[Track]) -> None:
        from mavtool.io.images import encode_image

        enc = "16UC1" if depth.dtype == np.uint16 else "32FC1"
        self.writer.write(DEPTH_TOPIC, stamp_ns, encode_image(depth, enc, stamp_ns=stamp_ns, frame_id=CAMERA_FRAME))
        if T_W_C is not None:
            self.writer.write(TF_TOPIC, stamp_ns, camera_tf(stamp_ns, T_W_C))
        self.writer.write(MARKER_TOPIC, stamp_ns, frame_markers(stamp_ns, cubes, tracks))

    def close(self) -> None:
        self.writer.close()

    def abort(self) -> None:
        self.writer.abort()


# ---------------------------------------------------------------- reading truth markers fast
#
# The ground truth /truth/obstacles is one MarkerArray per depth frame; the evaluation needs
# only each marker's stamp, id, type, action, pose and scale. The generic decoder builds every
# field of every marker (and compiles its deserialiser for each log opened), which cost more
# than the tracking itself; :func:`cube_rows_cdr` reads the needed fields straight from the
# CDR payload and checks the rest of the layout, and the caller decodes generically whenever
# it returns None (another encoding or layout, or a damaged payload).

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
    (like :func:`mavtool.detect.run.cube_rows` of the decoded message).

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
