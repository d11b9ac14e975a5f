"""Pose topics and TF chains from logs: exact values and header stamps, bad input, shared data."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mavtool.errors import BadInput
from mavtool.io.poses import parse_log_spec, read_pose_topic

from .test_log_synthetic import KINDS, header, make_msg, store_for, write_log

T0 = 1_700_000_000_000_000_000  # header stamps (ns); record times are 3 ms later


def _pose(store: Any, typename: str, t_ns: int, p: np.ndarray, q_wxyz: np.ndarray, frame: str = "world") -> Any:
    msg = make_msg(store, typename, header=header(store, t_ns, frame))
    if typename == "geometry_msgs/msg/TransformStamped":
        msg.child_frame_id = "body"
        v, r = msg.transform.translation, msg.transform.rotation
    else:
        pose = msg.pose if typename == "geometry_msgs/msg/PoseStamped" else msg.pose.pose
        v, r = pose.position, pose.orientation
    v.x, v.y, v.z = (float(x) for x in p)
    r.w, r.x, r.y, r.z = (float(x) for x in q_wxyz)
    return msg


def _truth(n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t_ns = T0 + np.cumsum(rng.integers(5_000_000, 8_000_000, n))
    p = rng.normal(size=(n, 3))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return t_ns, p, q


TYPES = [
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry",
]


@pytest.mark.parametrize("kind", KINDS)
def test_pose_types_exact_with_header_stamps(tmp_path: Path, kind: str) -> None:
    store = store_for(kind)
    t_ns, p, q = _truth(25)
    recs = []
    for typename in TYPES:
        topic = "/" + typename.rsplit("/", 1)[1].lower()
        recs += [(topic, typename, int(t) + 3_000_000, _pose(store, typename, int(t), p[i], q[i])) for i, t in enumerate(t_ns)]
    path = write_log(tmp_path / "log", kind, recs)
    for typename in TYPES:
        topic = "/" + typename.rsplit("/", 1)[1].lower()
        traj = read_pose_topic(path, topic)
        assert traj.name == topic and len(traj) == 25
        # evo's stamp arithmetic: sec + nanosec * 1e-9 in float64
        expect_t = np.array([float(t // 10**9) + float(t % 10**9) * 1e-9 for t in t_ns])
        np.testing.assert_array_equal(traj.t, expect_t)
        np.testing.assert_array_equal(traj.p_W, p)
        np.testing.assert_array_equal(traj.q_W_X, q)


def _tf_msg(store: Any, items: list[tuple[int, str, str, np.ndarray, np.ndarray]]) -> Any:
    transforms = []
    for t_ns, parent, child, p, q in items:
        tr = _pose(store, "geometry_msgs/msg/TransformStamped", t_ns, p, q, parent)
        tr.child_frame_id = child
        transforms.append(tr)
    return make_msg(store, "tf2_msgs/msg/TFMessage", transforms=transforms)


def _T(p: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q_wxyz, scalar_first=True).as_matrix()
    T[:3, 3] = p
    return T


@pytest.mark.parametrize("kind", ["ros1", "ros2-sqlite3", "mcap-ros2"])
def test_tf_chain_with_static_and_interpolated_links(tmp_path: Path, kind: str) -> None:
    store = store_for(kind)
    tf = "tf2_msgs/msg/TFMessage"
    n = 50
    t_body = T0 + np.arange(n) * 10_000_000  # world -> body at 100 Hz
    rng = np.random.default_rng(3)
    p_wb = rng.normal(size=(n, 3))
    q_wb = Rotation.random(n, random_state=4).as_quat(scalar_first=True)
    p_bc, q_bc = np.array([0.1, 0.02, -0.05]), Rotation.from_euler("zyx", [-90, 0, -90], degrees=True).as_quat(scalar_first=True)
    # map -> world at 20 Hz, moving linearly in x and turning about z at a constant rate
    t_map = T0 - 20_000_000 + np.arange(14) * 50_000_000
    recs = []
    for t in t_map:
        s = (t - T0) * 1e-9
        q = Rotation.from_euler("z", 0.5 * s).as_quat(scalar_first=True)
        recs.append(("/tf", tf, int(t), _tf_msg(store, [(int(t), "map", "world", np.array([2.0 * s, 1.0, 0.0]), q)])))
    for i, t in enumerate(t_body):
        recs.append(("/tf", tf, int(t) + 1000, _tf_msg(store, [(int(t), "/world", "body", p_wb[i], q_wb[i])])))
    recs.append(("/tf_static", tf, T0, _tf_msg(store, [(T0 - 10**9, "body", "cam", p_bc, q_bc)])))
    path = write_log(tmp_path / "tf", kind, recs)

    one = read_pose_topic(path, "/tf:world.body")  # a single link: the values as stored
    np.testing.assert_array_equal(one.p_W, p_wb)
    np.testing.assert_array_equal(one.q_W_X, q_wb)

    cam = read_pose_topic(path, "/tf:world.cam")  # static link composed on the right
    expect = np.array([_T(p_wb[i], q_wb[i]) @ _T(p_bc, q_bc) for i in range(n)])
    np.testing.assert_allclose(cam.T_W_X, expect, atol=1e-12)
    assert len(cam) == n and cam.t[0] == pytest.approx(T0 * 1e-9, abs=1e-6)

    inv = read_pose_topic(path, "/tf:cam.world")  # reversed chain: the inverse
    np.testing.assert_allclose(inv.T_W_X, np.linalg.inv(expect), atol=1e-10)

    full = read_pose_topic(path, "/tf:map.cam")  # map -> world interpolated at the body stamps
    s = (t_body - T0) * 1e-9
    T_mw = np.array([_T(np.array([2.0 * x, 1.0, 0.0]), Rotation.from_euler("z", 0.5 * x).as_quat(scalar_first=True)) for x in s])
    np.testing.assert_allclose(full.T_W_X, T_mw @ expect, atol=1e-9)
    np.testing.assert_array_equal(full.t, cam.t)

    with pytest.raises(BadInput, match="no TF chain"):
        read_pose_topic(path, "/tf:world.nowhere")
    with pytest.raises(BadInput, match=r"parent\.child"):
        read_pose_topic(path, "/tf:world")


def test_bad_pose_topics(tmp_path: Path) -> None:
    store = store_for("mcap-ros2")
    t_ns, p, q = _truth(10)
    ps = "geometry_msgs/msg/PoseStamped"
    p_nan = p.copy()
    p_nan[6, 1] = np.nan
    back = t_ns.copy()
    back[4] = back[3] - 1
    recs = [("/good", ps, int(t), _pose(store, ps, int(t), p[i], q[i])) for i, t in enumerate(t_ns)]
    recs += [("/nan", ps, int(t), _pose(store, ps, int(t), p_nan[i], q[i])) for i, t in enumerate(t_ns)]
    recs += [("/back", ps, int(t), _pose(store, ps, int(t_ns[i]), p[i], q[i])) for i, t in enumerate(back)]
    recs.append(("/imu", "sensor_msgs/msg/Imu", int(t_ns[0]), make_msg(store, "sensor_msgs/msg/Imu")))
    # /back: record times in order, header stamps going backwards at index 4
    recs = [r for r in recs if r[0] != "/back"] + [
        ("/back", ps, int(t_ns[i]), _pose(store, ps, int(back[i]), p[i], q[i])) for i in range(10)
    ]
    path = write_log(tmp_path / "bad", "mcap-ros2", recs, empty_topics=[("/empty", ps)])
    assert len(read_pose_topic(path, "/good", name="gt")) == 10
    with pytest.raises(BadInput, match="NaN or infinite pose at message index 6") as e:
        read_pose_topic(path, "/nan")
    assert e.value.topic == "/nan" and e.value.path == str(path)
    with pytest.raises(BadInput, match="backwards at message index 4"):
        read_pose_topic(path, "/back")
    with pytest.raises(BadInput, match="not a pose type"):
        read_pose_topic(path, "/imu")
    with pytest.raises(BadInput, match="no such topic"):
        read_pose_topic(path, "/missing")
    with pytest.raises(BadInput, match="no messages"):
        read_pose_topic(path, "/empty")


def test_parse_log_spec(tmp_path: Path) -> None:
    bag = write_log(tmp_path / "flight", "ros1", [])
    folder = write_log(tmp_path / "run2", "ros2-sqlite3", [])
    assert parse_log_spec(f"{bag}:/vrpn/pose") == (bag, "/vrpn/pose")
    assert parse_log_spec(f"{bag}:/tf:world.base_link") == (bag, "/tf:world.base_link")
    assert parse_log_spec(f"{bag}:groundtruth") == (bag, "groundtruth")
    assert parse_log_spec(f"{folder}:/odom") == (folder, "/odom")
    assert parse_log_spec(str(tmp_path / "missing.bag") + ":/odom") is None
    assert parse_log_spec("traj.txt") is None
    (tmp_path / "est.txt").write_text("0 0 0 0 0 0 0 1\n")
    assert parse_log_spec(f"{tmp_path / 'est.txt'}:/odom") is None


# ------------------------------------------------------------------ shared data


def test_ros_example_bag_against_rosbags(shared_data: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = shared_data / "trajectories/ROS_example.bag"
    counts = {"groundtruth": 12765, "ORB-SLAM": 8362, "S-PTAM": 5439}
    from mavtool.io.log import open_log

    with open_log(path) as log:
        last_ns = {topic: log.topics[topic].last_ns for topic in counts}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS1_NOETIC)) as r:
        ref = {}
        for topic in counts:
            conns = [c for c in r.connections if c.topic == topic]
            first = next(iter(r.messages(connections=conns)))
            *_, last = r.messages(connections=conns, start=last_ns[topic])  # the messages at the last record time
            ref[topic] = tuple(r.deserialize(raw, c.msgtype) for c, _, raw in (first, last))
    for topic, n in counts.items():
        traj = read_pose_topic(path, topic)
        assert len(traj) == n
        for i, m in ((0, ref[topic][0]), (-1, ref[topic][1])):
            assert traj.t[i] == m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
            pos, ori = m.pose.position, m.pose.orientation
            assert tuple(traj.p_W[i]) == (pos.x, pos.y, pos.z)
            assert tuple(traj.q_W_X[i]) == (ori.w, ori.x, ori.y, ori.z)


def test_nav2_mcap_against_mcap_ros2_decoder(shared_data: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = shared_data / "trajectories/nav2_turtlebot.mcap"
    with path.open("rb") as f:
        decoded: dict[str, list] = {"/odom": [], "/amcl_pose": []}
        for _s, ch, _m, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=list(decoded)):
            decoded[ch.topic].append(msg)
    for topic, n in (("/odom", 2639), ("/amcl_pose", 135)):
        traj = read_pose_topic(path, topic)
        assert len(traj) == n == len(decoded[topic])
        stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in decoded[topic]])
        pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in decoded[topic]])
        ori = np.array([[m.pose.pose.orientation.w, m.pose.pose.orientation.x, m.pose.pose.orientation.y, m.pose.pose.orientation.z] for m in decoded[topic]])
        np.testing.assert_array_equal(traj.t, stamps)
        np.testing.assert_array_equal(traj.p_W, pos)
        np.testing.assert_array_equal(traj.q_W_X, ori)


def test_tf_example_ros1_and_ros2_agree_and_compose(shared_data: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = shared_data / "trajectories/tf_example.bag"
    folder = shared_data / "trajectories/tf_example"
    a = read_pose_topic(bag, "/tf:odom.base_link")
    b = read_pose_topic(folder, "/tf:odom.base_link")
    assert len(a) == len(b) == 517
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_allclose(a.T_W_X, b.T_W_X, atol=1e-12)
    # independent composition: odom->base_footprint (dynamic) times base_footprint->base_link (static)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS1_NOETIC)) as r:
        static = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages(connections=[c for c in r.connections if c.topic == "/tf_static"])]
        dyn = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages(connections=[c for c in r.connections if c.topic == "/tf"])]
    (st,) = [tr for m in static for tr in m.transforms if tr.child_frame_id.lstrip("/") == "base_link"]
    trs = [tr for m in dyn for tr in m.transforms if tr.child_frame_id.lstrip("/") == "base_footprint"]
    assert len(trs) == 517

    def mat(tr: Any) -> np.ndarray:
        v, q = tr.transform.translation, tr.transform.rotation
        return _T(np.array([v.x, v.y, v.z]), np.array([q.w, q.x, q.y, q.z]))

    expect = np.array([mat(tr) @ mat(st) for tr in trs])
    np.testing.assert_allclose(a.T_W_X, expect, atol=1e-12)
    assert a.t[0] == trs[0].header.stamp.sec + trs[0].header.stamp.nanosec * 1e-9
    foot = read_pose_topic(bag, "/tf:odom.base_footprint")
    np.testing.assert_allclose(foot.T_W_X, np.array([mat(tr) for tr in trs]), atol=1e-12)


def test_log_spec_on_shared_data(shared_data: Path) -> None:
    bag = shared_data / "trajectories/ROS_example.bag"
    assert parse_log_spec(f"{bag}:groundtruth") == (bag, "groundtruth")
    mc = shared_data / "trajectories/nav2_turtlebot.mcap"
    assert parse_log_spec(f"{mc}:/tf:map.base_link") == (mc, "/tf:map.base_link")
