"""Ground truth written into every synthetic log, and the ROS messages that carry it.

Truth topics (standard messages, so Foxglove and RViz display them):

- ``/truth/camera_pose`` geometry_msgs/PoseStamped, frame ``world``: T_W_C of the left
  infrared camera at the true exposure time of every image (infrared and depth); the
  header stamp is the image's stamp (true time minus the camera-IMU time shift).
- ``/truth/imu_state`` nav_msgs/Odometry, frame ``world``, child ``camera_imu_frame``:
  pose = T_W_I; ``twist.linear`` = velocity of I in **W** (m/s, world frame, unlike the
  ROS convention of the child frame); ``twist.angular`` = angular velocity of I in **I**
  (rad/s, what a noise-free gyro reads). Covariances are zero. Stamped at every IMU stamp
  (union of accelerometer and gyroscope stamps; scenes may decimate it, see
  ``Scene.truth_imu_decimation``: ``imu-static`` writes it at ~1 Hz).
- ``/truth/imu_bias`` geometry_msgs/AccelStamped, frame ``camera_imu_frame``:
  ``accel.linear`` = accelerometer bias (m/s^2), ``accel.angular`` = gyroscope bias
  (rad/s), at the same stamps as ``/truth/imu_state``.
- ``/truth/obstacles`` visualization_msgs/MarkerArray of CUBE markers (ns ``obstacles``,
  id = obstacle id, frame ``world``): box centre, yaw (orientation) and size (scale) at
  every depth stamp, stamped with the depth image's stamp (true time of the exposure).

Static truth (intrinsics, extrinsics, time shift, noise parameters, scene, seed, version)
is one JSON document: the MCAP metadata record ``mavtool.truth`` (key ``json``), the ROS 2
bag's ``custom_data`` and, for every format, the sidecar file ``<log>.truth.json``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import matrix_to_quat_wxyz
from mavtool.io.writer import TYPESTORE

FloatArray = NDArray[np.float64]
T = TYPESTORE.types

WORLD = "world"
IMU_FRAME = "camera_imu_frame"
INFRA1_FRAME = "camera_infra1_optical_frame"
INFRA2_FRAME = "camera_infra2_optical_frame"
DEPTH_FRAME = "camera_depth_optical_frame"
MARKER_FRAME = "mav_marker"

ODOMETRY_FIELDS = 85
"""Float64 fields of nav_msgs/Odometry after the two strings: pose 7, cov 36, twist 6, cov 36."""


def header(stamp_ns: int, frame_id: str) -> Any:
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)),
        frame_id=frame_id,
    )


def pose_values(T_W_X: FloatArray) -> FloatArray:
    """(n, 7) geometry_msgs/Pose fields: position x y z, orientation x y z w."""
    q = matrix_to_quat_wxyz(T_W_X[:, :3, :3])
    return np.concatenate([T_W_X[:, :3, 3], q[:, 1:], q[:, :1]], axis=1)


def odometry_values(T_W_I: FloatArray, v_W: FloatArray, omega_I: FloatArray) -> FloatArray:
    """(n, 85) nav_msgs/Odometry fields (module docstring), zero covariances."""
    n = T_W_I.shape[0]
    out = np.zeros((n, ODOMETRY_FIELDS))
    out[:, :7] = pose_values(T_W_I)
    out[:, 43:46] = v_W
    out[:, 46:49] = omega_I
    return out


def transform_stamped(stamp_ns: int, parent: str, child: str, T_P_C: FloatArray) -> Any:
    """geometry_msgs/TransformStamped of ``child`` in ``parent``."""
    q = matrix_to_quat_wxyz(T_P_C[:3, :3])
    return T["geometry_msgs/msg/TransformStamped"](
        header=header(stamp_ns, parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(T_P_C[0, 3]), y=float(T_P_C[1, 3]), z=float(T_P_C[2, 3])),
            rotation=T["geometry_msgs/msg/Quaternion"](x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])),
        ),
    )


def obstacle_markers(
    stamp_ns: int, ids: list[int], centres: FloatArray, yaws: FloatArray, sizes: FloatArray
) -> Any:
    """visualization_msgs/MarkerArray of CUBE markers (one per obstacle) in frame ``world``."""
    Marker: Any = T["visualization_msgs/msg/Marker"]
    markers = []
    for i, oid in enumerate(ids):
        half = 0.5 * float(yaws[i])
        markers.append(
            Marker(
                header=header(stamp_ns, WORLD),
                ns="obstacles",
                id=int(oid),
                type=Marker.CUBE,
                action=Marker.ADD,
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=float(centres[i, 0]), y=float(centres[i, 1]), z=float(centres[i, 2])),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(half)), w=float(np.cos(half))),
                ),
                scale=T["geometry_msgs/msg/Vector3"](x=float(sizes[i, 0]), y=float(sizes[i, 1]), z=float(sizes[i, 2])),
                color=T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.4, b=0.1, a=0.5),
                lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
                frame_locked=False,
                points=[],
                colors=[],
                texture_resource="",
                texture=T["sensor_msgs/msg/CompressedImage"](header=header(0, ""), format="", data=np.zeros(0, np.uint8)),
                uv_coordinates=[],
                text="",
                mesh_resource="",
                mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
                mesh_use_embedded_materials=False,
            )
        )
    return T["visualization_msgs/msg/MarkerArray"](markers=markers)


def matrix_list(T_A_B: FloatArray) -> list[list[float]]:
    return [[float(x) for x in row] for row in np.asarray(T_A_B)]
