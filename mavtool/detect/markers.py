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
