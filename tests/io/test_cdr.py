"""The fast payload decoders of mavtool.io.cdr against rosbags' deserializers on real serialized messages."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from mavtool.io.cdr import (
    cube_rows_cdr,
    decode_imu_block,
    decode_odometry_block,
    imu_layout_candidates,
    odometry_layout_candidates,
    pose_stamped_cdr,
)

HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
FOXY = get_typestore(Stores.ROS2_FOXY)
NOETIC = get_typestore(Stores.ROS1_NOETIC)


def _header(T: Any, rng: np.random.Generator, frame_len: int, ros1: bool = False) -> Any:
    kw: dict[str, Any] = {"frame_id": "abcdefghijklmnop"[:frame_len]}
    if ros1:
        kw["seq"] = int(rng.integers(0, 2**32))
    kw["stamp"] = T["builtin_interfaces/msg/Time"](sec=int(rng.integers(0, 2**31)), nanosec=int(rng.integers(0, 10**9)))
    return T["std_msgs/msg/Header"](**kw)


def _vec(T: Any, name: str, v: np.ndarray) -> Any:
    return T[name](**{k: float(x) for k, x in zip("xyzw", v, strict=False)})


# ---------------------------------------------------------------- PoseStamped
def test_pose_stamped_matches_rosbags() -> None:
    T = HUMBLE.types
    rng = np.random.default_rng(3)
    name = "geometry_msgs/msg/PoseStamped"
    for k in range(60):
        p, q = rng.normal(size=3) * 10 ** rng.uniform(-3, 6), rng.normal(size=4)
        msg = T[name](header=_header(T, rng, k % 13), pose=T["geometry_msgs/msg/Pose"](
            position=_vec(T, "geometry_msgs/msg/Point", p), orientation=_vec(T, "geometry_msgs/msg/Quaternion", q)))
        raw = bytes(HUMBLE.serialize_cdr(msg, name))
        ref = HUMBLE.deserialize_cdr(raw, name)
        st, po, ori = ref.header.stamp, ref.pose.position, ref.pose.orientation
        assert pose_stamped_cdr(raw) == (st.sec, st.nanosec, po.x, po.y, po.z, ori.w, ori.x, ori.y, ori.z)
        assert pose_stamped_cdr(raw[:-4]) is None  # truncated
        assert pose_stamped_cdr(raw + bytes(8)) is None  # longer than a PoseStamped
        assert pose_stamped_cdr(bytes(HUMBLE.serialize_cdr(msg, name, little_endian=False))) is None


def test_pose_stamped_refuses_other_messages() -> None:
    T = HUMBLE.types
    name = "geometry_msgs/msg/PointStamped"
    msg = T[name](header=_header(T, np.random.default_rng(0), 5), point=_vec(T, "geometry_msgs/msg/Point", np.ones(3)))
    assert pose_stamped_cdr(bytes(HUMBLE.serialize_cdr(msg, name))) is None
    assert pose_stamped_cdr(b"") is None


# ---------------------------------------------------------------- MarkerArray
def _marker(store: Any, rng: np.random.Generator, i: int) -> Any:
    T = store.types
    M = T["visualization_msgs/msg/Marker"]
    fields = M.__dataclass_fields__
    kw: dict[str, Any] = {
        "header": _header(T, rng, int(rng.integers(0, 12))),
        "ns": "n" * int(rng.integers(0, 9)),
        "id": int(rng.integers(-(2**31), 2**31)),
        "type": int(rng.choice([0, 1, 1, 1, 2, 9])),
        "action": int(rng.choice([0, 0, 0, 2, 3])),
        "pose": T["geometry_msgs/msg/Pose"](position=_vec(T, "geometry_msgs/msg/Point", rng.normal(size=3)),
                                            orientation=_vec(T, "geometry_msgs/msg/Quaternion", rng.normal(size=4))),
        "scale": _vec(T, "geometry_msgs/msg/Vector3", rng.uniform(0.1, 3, 3)),
        "color": T["std_msgs/msg/ColorRGBA"](r=0.1, g=0.2, b=0.3, a=0.4),
        "lifetime": T["builtin_interfaces/msg/Duration"](sec=int(rng.integers(0, 9)), nanosec=int(rng.integers(0, 10**9))),
        "frame_locked": bool(rng.integers(0, 2)),
        "points": [_vec(T, "geometry_msgs/msg/Point", rng.normal(size=3)) for _ in range(int(rng.integers(0, 3)))],
        "colors": [T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.0, b=0.0, a=1.0) for _ in range(int(rng.integers(0, 3)))],
        "text": "t" * int(rng.integers(0, 7)),
        "mesh_resource": "m" * int(rng.integers(0, 5)),
        "mesh_use_embedded_materials": bool(rng.integers(0, 2)),
    }
    if "texture" in fields:  # Humble and later
        kw["texture_resource"] = "r" * int(rng.integers(0, 4))
        kw["texture"] = T["sensor_msgs/msg/CompressedImage"](header=_header(T, rng, int(rng.integers(0, 5))), format="png",
                                                            data=rng.integers(0, 256, int(rng.integers(0, 7))).astype(np.uint8))
        kw["uv_coordinates"] = [T["visualization_msgs/msg/UVCoordinate"](u=0.5, v=0.25) for _ in range(int(rng.integers(0, 3)))]
        kw["mesh_file"] = T["visualization_msgs/msg/MeshFile"](filename="f" * int(rng.integers(0, 4)),
                                                               data=np.zeros(int(rng.integers(0, 5)), np.uint8))
    return M(**kw)


@pytest.mark.parametrize("store", [HUMBLE, FOXY], ids=["humble", "foxy"])
def test_marker_array_matches_rosbags(store: Any) -> None:
    name = "visualization_msgs/msg/MarkerArray"
    rng = np.random.default_rng(11)
    for k in range(30):
        msg = store.types[name](markers=[_marker(store, rng, i) for i in range(k % 7)])
        raw = bytes(store.serialize_cdr(msg, name))
        ref = store.deserialize_cdr(raw, name)
        stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in ref.markers]
        cubes = [m for m in ref.markers if m.type == 1 and m.action == 0]
        ids = [m.id for m in cubes]
        rows = [(m.pose.position.x, m.pose.position.y, m.pose.position.z, m.pose.orientation.w, m.pose.orientation.x,
                 m.pose.orientation.y, m.pose.orientation.z, m.scale.x, m.scale.y, m.scale.z) for m in cubes]
        assert cube_rows_cdr(raw) == (stamps, ids, rows)
        for cut in (1, 5, len(raw) // 2):  # damaged payloads are left to the generic decoder
            if len(raw) - cut > 8:
                assert cube_rows_cdr(raw[:-cut]) is None
        if ref.markers:
            assert cube_rows_cdr(bytes(store.serialize_cdr(msg, name, little_endian=False))) is None


# ---------------------------------------------------------------- Imu
def _imu(store: Any, rng: np.random.Generator, frame_len: int, ros1: bool) -> Any:
    T = store.types
    return T["sensor_msgs/msg/Imu"](
        header=_header(T, rng, frame_len, ros1),
        orientation=_vec(T, "geometry_msgs/msg/Quaternion", rng.normal(size=4)),
        orientation_covariance=rng.normal(size=9),
        angular_velocity=_vec(T, "geometry_msgs/msg/Vector3", rng.normal(size=3)),
        angular_velocity_covariance=rng.normal(size=9),
        linear_acceleration=_vec(T, "geometry_msgs/msg/Vector3", rng.normal(size=3) * 9.81),
        linear_acceleration_covariance=rng.normal(size=9),
    )


@pytest.mark.parametrize("family", ["cdr", "ros1"])
@pytest.mark.parametrize("frame_len", [0, 1, 3, 4, 7, 12])
def test_imu_block_matches_rosbags(family: str, frame_len: int) -> None:
    store = NOETIC if family == "ros1" else HUMBLE
    name = "sensor_msgs/msg/Imu"
    rng = np.random.default_rng(frame_len)
    msgs = [_imu(store, rng, frame_len, family == "ros1") for _ in range(25)]
    ser = store.serialize_ros1 if family == "ros1" else store.serialize_cdr
    deser = store.deserialize_ros1 if family == "ros1" else store.deserialize_cdr
    raws = [bytes(ser(m, name)) for m in msgs]
    layouts = [c for c in imu_layout_candidates(raws[0]) if c.family == family]
    assert len(layouts) == 1 and layouts[0].size == len(raws[0])
    t, a, g = decode_imu_block(raws, layouts[0])
    refs = [deser(r, name) for r in raws]
    assert t.tolist() == [r.header.stamp.sec * 1_000_000_000 + r.header.stamp.nanosec for r in refs]
    la = [[r.linear_acceleration.x, r.linear_acceleration.y, r.linear_acceleration.z] for r in refs]
    av = [[r.angular_velocity.x, r.angular_velocity.y, r.angular_velocity.z] for r in refs]
    assert a.tolist() == la and g.tolist() == av


def test_imu_layout_refuses_other_sizes() -> None:
    rng = np.random.default_rng(5)
    raw = bytes(HUMBLE.serialize_cdr(_imu(HUMBLE, rng, 4, False), "sensor_msgs/msg/Imu"))
    assert imu_layout_candidates(raw[:-8]) == [] and imu_layout_candidates(raw + bytes(8)) == []
    assert imu_layout_candidates(raw[:10]) == []


# ---------------------------------------------------------------- Odometry
def _odometry(store: Any, rng: np.random.Generator, frame_len: int, child_len: int, ros1: bool) -> Any:
    T = store.types
    pose = T["geometry_msgs/msg/Pose"](position=_vec(T, "geometry_msgs/msg/Point", rng.normal(size=3)),
                                       orientation=_vec(T, "geometry_msgs/msg/Quaternion", rng.normal(size=4)))
    twist = T["geometry_msgs/msg/Twist"](linear=_vec(T, "geometry_msgs/msg/Vector3", rng.normal(size=3)),
                                         angular=_vec(T, "geometry_msgs/msg/Vector3", rng.normal(size=3)))
    return T["nav_msgs/msg/Odometry"](
        header=_header(T, rng, frame_len, ros1), child_frame_id="qrstuvwxyzabcdef"[:child_len],
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=rng.normal(size=36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=rng.normal(size=36)),
    )


@pytest.mark.parametrize("family", ["cdr", "ros1"])
@pytest.mark.parametrize(("frame_len", "child_len"), [(0, 0), (1, 3), (5, 16), (7, 2), (12, 9)])
def test_odometry_block_matches_rosbags(family: str, frame_len: int, child_len: int) -> None:
    store = NOETIC if family == "ros1" else HUMBLE
    name = "nav_msgs/msg/Odometry"
    rng = np.random.default_rng(10 * frame_len + child_len)
    msgs = [_odometry(store, rng, frame_len, child_len, family == "ros1") for _ in range(20)]
    ser = store.serialize_ros1 if family == "ros1" else store.serialize_cdr
    deser = store.deserialize_ros1 if family == "ros1" else store.deserialize_cdr
    raws = [bytes(ser(m, name)) for m in msgs]
    layouts = [c for c in odometry_layout_candidates(raws[0]) if c.family == family]
    assert len(layouts) == 1 and layouts[0].size == len(raws[0])
    t, p, q, v = decode_odometry_block(raws, layouts[0])
    refs = [deser(r, name) for r in raws]
    assert t.tolist() == [r.header.stamp.sec * 1_000_000_000 + r.header.stamp.nanosec for r in refs]
    assert p.tolist() == [[r.pose.pose.position.x, r.pose.pose.position.y, r.pose.pose.position.z] for r in refs]
    o = [r.pose.pose.orientation for r in refs]
    assert q.tolist() == [[x.w, x.x, x.y, x.z] for x in o]
    assert v.tolist() == [[r.twist.twist.linear.x, r.twist.twist.linear.y, r.twist.twist.linear.z] for r in refs]


def test_odometry_layout_refuses_other_sizes() -> None:
    rng = np.random.default_rng(6)
    raw = bytes(HUMBLE.serialize_cdr(_odometry(HUMBLE, rng, 5, 3, False), "nav_msgs/msg/Odometry"))
    assert odometry_layout_candidates(raw[:-8]) == [] and odometry_layout_candidates(raw + bytes(8)) == []
    imu = bytes(HUMBLE.serialize_cdr(_imu(HUMBLE, rng, 4, False), "sensor_msgs/msg/Imu"))
    assert odometry_layout_candidates(imu) == []
