"""Builders of the ROS 2 messages mavtool writes (rosbags objects of :data:`~mavtool.io.serialize.TYPESTORE`).

Units and frames: stamps int ns (header ``stamp`` = sec, nanosec); positions and scales m;
yaws rad about z of the message's frame; quaternions (w, x, y, z) where given as arrays.
Marker arrays: the obstacle truth of synthetic logs (:func:`obstacle_markers`, CUBE per
obstacle), the detections and tracks of a detection run (:func:`detection_markers`, from
plain arrays: :class:`MarkedBoxes`, :class:`MarkedTracks`) and the obstacle ellipsoids of
planning runs (:func:`ellipsoid_marker`, with plans as :func:`yaw_path`). Fixed-layout value rows
(:func:`pose_values`, :func:`odometry_values`, :func:`odometry_covariance_values`) feed
:func:`mavtool.io.serialize.fixed_layout_payloads`. Covariances are row-major 6x6 in ROS order
(x, y, z, then rotation about x, y, z).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import matrix_to_quat_wxyz
from mavtool.io.serialize import TYPESTORE

FloatArray = NDArray[np.float64]
T = TYPESTORE.types

# frame ids (realsense-ros names; ``world`` is the mocap frame, ``mav_marker`` the MAV's mocap body)
WORLD = "world"
IMU_FRAME = "camera_imu_frame"
INFRA1_FRAME = "camera_infra1_optical_frame"
INFRA2_FRAME = "camera_infra2_optical_frame"
DEPTH_FRAME = "camera_depth_optical_frame"
MARKER_FRAME = "mav_marker"

#: visualization_msgs/Marker types and actions used here
CUBE, SPHERE, ARROW, TEXT_VIEW_FACING = 1, 2, 0, 9
ADD, DELETEALL = 0, 3

ODOMETRY_FIELDS = 85
"""Float64 fields of nav_msgs/Odometry after the two strings: pose 7, cov 36, twist 6, cov 36."""

Rgba = tuple[float, float, float, float]


def header(stamp_ns: int, frame_id: str) -> Any:
    """std_msgs/Header at ``stamp_ns`` (int ns) in ``frame_id``."""
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)),
        frame_id=frame_id,
    )


def point(p: FloatArray | Sequence[float]) -> Any:
    """geometry_msgs/Point of the first three entries of ``p`` (m)."""
    return T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2]))


def vector3(v: FloatArray | Sequence[float]) -> Any:
    """geometry_msgs/Vector3 of the first three entries of ``v``."""
    return T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def yaw_pose(p: FloatArray | Sequence[float], yaw: float) -> Any:
    """geometry_msgs/Pose at position ``p`` (m) rotated by ``yaw`` (rad) about z."""
    half = 0.5 * float(yaw)
    return T["geometry_msgs/msg/Pose"](
        position=point(p),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(half)), w=float(np.cos(half))),
    )


def pose_stamped(stamp_ns: int, frame_id: str, p: FloatArray | Sequence[float], yaw: float) -> Any:
    """geometry_msgs/PoseStamped at ``p`` (m) with ``yaw`` (rad) about z of ``frame_id``."""
    return T["geometry_msgs/msg/PoseStamped"](header=header(stamp_ns, frame_id), pose=yaw_pose(p, yaw))


def pose_stamped_se3(stamp_ns: int, frame_id: str, T_F_X: FloatArray) -> Any:
    """geometry_msgs/PoseStamped of the pose T_F_X (4x4, m) of a frame X in ``frame_id`` F."""
    q = matrix_to_quat_wxyz(T_F_X[:3, :3])
    return T["geometry_msgs/msg/PoseStamped"](
        header=header(stamp_ns, frame_id),
        pose=T["geometry_msgs/msg/Pose"](
            position=point(T_F_X[:3, 3]),
            orientation=T["geometry_msgs/msg/Quaternion"](x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])),
        ),
    )


def path(stamp_ns: int, frame_id: str, poses: Sequence[Any]) -> Any:
    """nav_msgs/Path of PoseStamped messages ``poses``."""
    return T["nav_msgs/msg/Path"](header=header(stamp_ns, frame_id), poses=list(poses))


def marker(
    stamp_ns: int,
    ns: str,
    mid: int,
    mtype: int,
    p: FloatArray | Sequence[float],
    yaw: float,
    scale: FloatArray | Sequence[float],
    rgba: Rgba,
    *,
    frame_id: str = WORLD,
    action: int = ADD,
    points: Sequence[FloatArray] = (),
    text: str = "",
    lifetime_ns: int = 0,
    texture_header: tuple[int, str] = (0, ""),
) -> Any:
    """visualization_msgs/Marker (ROS 2 Humble layout) at ``p`` (m) with ``yaw`` (rad), ``scale`` (m).

    ``lifetime_ns``: 0 = forever; ``texture_header``: (stamp ns, frame id) of the unused texture.
    """
    return T["visualization_msgs/msg/Marker"](
        header=header(stamp_ns, frame_id),
        ns=ns,
        id=int(mid),
        type=int(mtype),
        action=int(action),
        pose=yaw_pose(p, yaw),
        scale=vector3(scale),
        color=T["std_msgs/msg/ColorRGBA"](r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=lifetime_ns // 1_000_000_000, nanosec=lifetime_ns % 1_000_000_000),
        frame_locked=False,
        points=[point(q) for q in points],
        colors=[],
        texture_resource="",
        texture=T["sensor_msgs/msg/CompressedImage"](header=header(*texture_header), format="", data=np.zeros(0, np.uint8)),
        uv_coordinates=[],
        text=text,
        mesh_resource="",
        mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False,
    )


def yaw_path(stamp_ns: int, p: FloatArray, yaw: FloatArray, dt: float, frame_id: str = WORLD) -> Any:
    """nav_msgs/Path of poses p (n, 3) m with yaws (n,) rad about z, pose k stamped
    ``stamp_ns + round(k dt 1e9)`` (dt in s)."""
    poses = [pose_stamped(stamp_ns + round(k * dt * 1e9), frame_id, p[k], float(yaw[k])) for k in range(len(p))]
    return path(stamp_ns, frame_id, poses)


def ellipsoid_marker(stamp_ns: int, oid: int, p: FloatArray, semi_axes: FloatArray | Sequence[float], yaw: float) -> Any:
    """SPHERE marker (ns ``obstacles``, id ``oid``, yellow, frame ``world``, lifetime 0.2 s) of
    an ellipsoid with centre p (m), semi-axes (3,) m and yaw (rad): scale = 2 x semi-axes."""
    scale = [2 * float(a) for a in semi_axes[:3]]
    return marker(stamp_ns, "obstacles", oid, SPHERE, p, yaw, scale, (1.0, 0.8, 0.0, 0.6),
                  lifetime_ns=200_000_000, texture_header=(stamp_ns, WORLD))


def marker_array(markers: Sequence[Any]) -> Any:
    """visualization_msgs/MarkerArray of ``markers``."""
    return T["visualization_msgs/msg/MarkerArray"](markers=list(markers))


def obstacle_markers(
    stamp_ns: int, ids: Sequence[int], centres: FloatArray, yaws: FloatArray, sizes: FloatArray
) -> Any:
    """MarkerArray of CUBE markers (ns ``obstacles``, one per obstacle) in frame ``world``:
    centres (n, 3) m, yaws (n,) rad, sizes (n, 3) l, w, h m."""
    return marker_array([
        marker(stamp_ns, "obstacles", int(oid), CUBE, centres[i], float(yaws[i]), sizes[i], (1.0, 0.4, 0.1, 0.5))
        for i, oid in enumerate(ids)
    ])


@dataclass(frozen=True)
class MarkedBoxes:
    """Boxes to draw (n of them): centres p_W (n, 3) m, yaws (n,) rad, sizes (n, 3) l, w, h m."""

    p_W: FloatArray
    yaw: FloatArray
    size: FloatArray


@dataclass(frozen=True)
class MarkedTracks:
    """Tracks to draw (n of them): ids (n,), centres p_W (n, 3) m, velocities v_W (n, 3) m/s,
    yaws (n,) rad, sizes (n, 3) l, w, h m, and the diameters (n, 3) m of their ellipsoids."""

    ids: Sequence[int]
    p_W: FloatArray
    v_W: FloatArray
    yaw: FloatArray
    size: FloatArray
    diameters: FloatArray


def detection_markers(stamp_ns: int, boxes: MarkedBoxes, tracks: MarkedTracks) -> Any:
    """The MarkerArray of one frame of a detection run, frame ``world``: a DELETEALL marker
    first, ns ``detections`` CUBE per box (blue), then per track ns ``tracks`` SPHERE
    (orange, the ellipsoid's diameters), ns ``velocity`` ARROW along 1 s of its velocity and
    ns ``ids`` TEXT with the id above it."""
    zero = np.zeros(3)
    out = [marker(stamp_ns, "", 0, CUBE, zero, 0.0, np.ones(3), (0, 0, 0, 0), action=DELETEALL)]
    for i in range(len(boxes.p_W)):
        out.append(marker(stamp_ns, "detections", i, CUBE, boxes.p_W[i], float(boxes.yaw[i]), boxes.size[i],
                          (0.2, 0.4, 1.0, 0.4)))
    for k, tid in enumerate(tracks.ids):
        p, v, size = tracks.p_W[k], tracks.v_W[k], tracks.size[k]
        yaw = float(tracks.yaw[k])
        out.append(marker(stamp_ns, "tracks", tid, SPHERE, p, yaw, tracks.diameters[k], (1.0, 0.6, 0.1, 0.35)))
        out.append(marker(stamp_ns, "velocity", tid, ARROW, zero, 0.0, np.array([0.05, 0.1, 0.1]), (1.0, 0.1, 0.1, 1.0),
                          points=[p, p + v]))
        out.append(marker(stamp_ns, "ids", tid, TEXT_VIEW_FACING, p + [0, 0, 0.6 * size[2] + 0.2], 0.0,
                          np.array([0.2, 0.2, 0.2]), (1, 1, 1, 1), text=str(int(tid))))
    return marker_array(out)


def transform_stamped(stamp_ns: int, parent: str, child: str, T_P_C: FloatArray) -> Any:
    """geometry_msgs/TransformStamped of ``child`` in ``parent`` (T_P_C 4x4, m)."""
    q = matrix_to_quat_wxyz(T_P_C[:3, :3])
    return T["geometry_msgs/msg/TransformStamped"](
        header=header(stamp_ns, parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(T_P_C[0, 3]), y=float(T_P_C[1, 3]), z=float(T_P_C[2, 3])),
            rotation=T["geometry_msgs/msg/Quaternion"](x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])),
        ),
    )


def tf_message(transforms: Sequence[Any]) -> Any:
    """tf2_msgs/TFMessage of TransformStamped messages."""
    return T["tf2_msgs/msg/TFMessage"](transforms=list(transforms))


def image_message(stamp_ns: int, frame_id: str, img: NDArray[Any], encoding: str) -> Any:
    """sensor_msgs/Image of a 2-D array ``img`` (rows packed, little-endian) in ``encoding``."""
    h, w = img.shape
    return T["sensor_msgs/msg/Image"](
        header=header(stamp_ns, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=w * img.dtype.itemsize,
        data=np.ascontiguousarray(img).view(np.uint8).reshape(-1),
    )


def camera_info_message(stamp_ns: int, frame_id: str, fields: Mapping[str, Any]) -> Any:
    """sensor_msgs/CameraInfo of ``fields`` (height, width, distortion_model, d, k, r, p;
    e.g. :meth:`mavtool.camera.PinholeCamera.camera_info_fields`), no binning, no ROI."""
    return T["sensor_msgs/msg/CameraInfo"](
        header=header(stamp_ns, frame_id),
        height=fields["height"],
        width=fields["width"],
        distortion_model=fields["distortion_model"],
        d=np.asarray(fields["d"], dtype=np.float64),
        k=np.asarray(fields["k"], dtype=np.float64),
        r=np.asarray(fields["r"], dtype=np.float64),
        p=np.asarray(fields["p"], dtype=np.float64),
        binning_x=0,
        binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )


def pose_values(T_W_X: FloatArray) -> FloatArray:
    """(n, 7) geometry_msgs/Pose fields of T_W_X (n, 4, 4): position x y z (m), orientation x y z w."""
    q = matrix_to_quat_wxyz(T_W_X[:, :3, :3])
    return np.concatenate([T_W_X[:, :3, 3], q[:, 1:], q[:, :1]], axis=1)


def odometry_values(T_W_I: FloatArray, v_W: FloatArray, omega_I: FloatArray) -> FloatArray:
    """(n, 85) nav_msgs/Odometry fields, zero covariances: pose T_W_I, twist.linear v_W (m/s,
    in W), twist.angular omega_I (rad/s, in I)."""
    n = T_W_I.shape[0]
    out = np.zeros((n, ODOMETRY_FIELDS))
    out[:, :7] = pose_values(T_W_I)
    out[:, 43:46] = v_W
    out[:, 46:49] = omega_I
    return out


def odometry_covariance_values(
    T_W_I: FloatArray, cov_pose: FloatArray, v_I: FloatArray, omega_I: FloatArray, cov_twist: FloatArray
) -> FloatArray:
    """(n, 85) nav_msgs/Odometry fields with covariances: pose T_W_I (n, 4, 4), its covariance
    ``cov_pose`` (n, 6, 6) in ROS order, twist.linear ``v_I`` (n, 3) m/s and twist.angular
    ``omega_I`` (n, 3) rad/s in the child frame, their covariance ``cov_twist`` (n, 6, 6)."""
    n = T_W_I.shape[0]
    out = np.empty((n, ODOMETRY_FIELDS))
    out[:, :7] = pose_values(T_W_I)
    out[:, 7:43] = np.asarray(cov_pose, dtype=np.float64).reshape(n, 36)
    out[:, 43:46] = v_I
    out[:, 46:49] = omega_I
    out[:, 49:85] = np.asarray(cov_twist, dtype=np.float64).reshape(n, 36)
    return out
