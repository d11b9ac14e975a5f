"""Logs written here (ROS 1 bag, ROS 2 sqlite3 / mcap folders, MCAP ros1 / ros2, unindexed MCAP)
read back with the counts, times, order and payloads written: runs without shared data.

``write_log`` and ``make_msg`` are also used by test_poses.py.
"""

from __future__ import annotations

import functools
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from mavtool.errors import BadInput
from mavtool.io.log import open_log
from mavtool.io.log_decode import default_typestore
from mavtool.io.stamps import stamp_ns

KINDS = ["ros1", "ros2-sqlite3", "ros2-mcap", "mcap-ros2", "mcap-ros1", "mcap-unindexed"]
Record = tuple[str, str, int, Any]  # topic, msgtype, log time ns, message object


@functools.cache
def store_for(kind: str) -> Any:
    """A fresh typestore for writing ``kind`` (ROS 1 Noetic + tf2_msgs/TFMessage, or ROS 2 Humble)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if kind in ("ros1", "mcap-ros1"):
        store = get_typestore(Stores.ROS1_NOETIC)
        if "tf2_msgs/msg/TFMessage" not in store.fielddefs:
            store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
        return store
    return get_typestore(Stores.ROS2_HUMBLE)


def make_msg(store: Any, typename: str, **fields: Any) -> Any:
    """An instance of ``typename`` from ``store``; fields not given get zero values (recursively)."""
    _consts, defs = store.fielddefs[typename]
    kwargs = {name: fields[name] if name in fields else _zero(store, desc) for name, desc in defs}
    return store.types[typename](**kwargs)


_NUMPY = {"float64": np.float64, "float32": np.float32, "uint8": np.uint8, "int8": np.int8, "uint16": np.uint16,
          "int16": np.int16, "uint32": np.uint32, "int32": np.int32, "uint64": np.uint64, "int64": np.int64}


def _zero(store: Any, desc: Any) -> Any:
    node, detail = desc
    if node.name == "BASE":
        base = detail[0]
        return "" if base == "string" else False if base == "bool" else 0.0 if base.startswith("float") else 0
    if node.name == "NAME":
        return make_msg(store, detail)
    (inner_node, inner), size = detail
    if inner_node.name == "BASE" and inner[0] in _NUMPY:
        return np.zeros(size if node.name == "ARRAY" else 0, _NUMPY[inner[0]])
    return [_zero(store, (inner_node, inner)) for _ in range(size if node.name == "ARRAY" else 0)]


def header(store: Any, t_ns: int, frame: str = "world") -> Any:
    stamp = make_msg(store, "builtin_interfaces/msg/Time", sec=t_ns // 10**9, nanosec=t_ns % 10**9)
    return make_msg(store, "std_msgs/msg/Header", stamp=stamp, frame_id=frame)


def write_log(path: Path, kind: str, records: list[Record], empty_topics: list[tuple[str, str]] = ()) -> Path:
    """Write ``records`` (sorted or not) as a log of ``kind``; returns the path to open."""
    store = store_for(kind)
    topics = list(dict.fromkeys([(r[0], r[1]) for r in records] + list(empty_topics)))
    if kind == "ros1":
        from rosbags.rosbag1 import Writer as Writer1

        out = path.with_suffix(".bag")
        with Writer1(out) as w:
            conns = {(t, ty): w.add_connection(t, ty, typestore=store) for t, ty in topics}
            for topic, ty, t, msg in sorted(records, key=lambda r: r[2]):
                w.write(conns[(topic, ty)], t, store.serialize_ros1(msg, ty))
        return out
    if kind.startswith("ros2-"):
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        plugin = StoragePlugin.SQLITE3 if kind == "ros2-sqlite3" else StoragePlugin.MCAP
        with Writer2(path, version=9, storage_plugin=plugin) as w:
            conns = {(t, ty): w.add_connection(t, ty, typestore=store) for t, ty in topics}
            for topic, ty, t, msg in sorted(records, key=lambda r: r[2]):
                w.write(conns[(topic, ty)], t, store.serialize_cdr(msg, ty))
        return path
    from mcap.writer import IndexType, Writer

    out = path.with_suffix(".mcap")
    ros1 = kind == "mcap-ros1"
    with out.open("wb") as f:
        if kind == "mcap-unindexed":
            w = Writer(f, index_types=IndexType.NONE, use_chunking=False, use_statistics=False, use_summary_offsets=False,
                       repeat_channels=False, repeat_schemas=False)
        else:
            w = Writer(f, chunk_size=2048)
        w.start(profile="ros1" if ros1 else "ros2", library="mavtool-tests")
        ids = {}
        for topic, ty in topics:
            text = store.generate_msgdef(ty, ros_version=1 if ros1 else 2)[0]
            schema_name = ty.replace("/msg/", "/") if ros1 else ty
            sid = w.register_schema(schema_name, "ros1msg" if ros1 else "ros2msg", text.encode())
            ids[(topic, ty)] = w.register_channel(topic, "ros1" if ros1 else "cdr", sid)
        # the unindexed variant keeps the given (possibly unsorted) order in the file
        recs = records if kind == "mcap-unindexed" else sorted(records, key=lambda r: r[2])
        for i, (topic, ty, t, msg) in enumerate(recs):
            raw = store.serialize_ros1(msg, ty) if ros1 else store.serialize_cdr(msg, ty)
            w.add_message(ids[(topic, ty)], log_time=t, data=bytes(raw), publish_time=t, sequence=i)
        w.finish()
    return out


def _records(kind: str) -> list[Record]:
    store = store_for(kind)
    recs: list[Record] = []
    for i in range(40):  # IMU at 200 Hz, record times 1 ms after the header stamps
        t = 1_000_000_000_000 + i * 5_000_000
        imu = make_msg(store, "sensor_msgs/msg/Imu", header=header(store, t, "imu"))
        imu.linear_acceleration.z = 9.81 + i
        recs.append(("/camera/imu", "sensor_msgs/msg/Imu", t + 1_000_000, imu))
    for i in range(10):
        t = 1_000_000_000_000 + i * 20_000_000 + 7
        ps = make_msg(store, "geometry_msgs/msg/PoseStamped", header=header(store, t))
        ps.pose.position.x = float(i)
        ps.pose.orientation.w = 1.0
        recs.append(("/vrpn_client_node/mav/pose", "geometry_msgs/msg/PoseStamped", t + 2_000_000, ps))
    s = make_msg(store, "std_msgs/msg/String", data="hello")
    recs.append(("/chatter", "std_msgs/msg/String", 1_100_000_000_000, s))
    return recs


@pytest.mark.parametrize("kind", KINDS)
def test_synthetic_log_reads_back(tmp_path: Path, kind: str) -> None:
    recs = _records(kind)
    if kind == "mcap-unindexed":
        recs = recs[::-1]  # out of log-time order in the file
    p = write_log(tmp_path / "log", kind, recs, empty_topics=[("/cmd_vel", "geometry_msgs/msg/Twist")])
    with open_log(p) as log:
        assert log.kind == {"ros1": "ros1", "ros2-sqlite3": "ros2", "ros2-mcap": "ros2"}.get(kind, "mcap")
        assert set(log.topics) == {"/camera/imu", "/vrpn_client_node/mav/pose", "/chatter", "/cmd_vel"}
        imu = log.topics["/camera/imu"]
        assert (imu.msgtype, imu.count, imu.role) == ("sensor_msgs/msg/Imu", 40, "imu")
        assert (imu.first_ns, imu.last_ns) == (1_000_001_000_000, 1_000_001_000_000 + 39 * 5_000_000)
        assert log.topics["/vrpn_client_node/mav/pose"].role == "mocap_pose"
        assert log.topics["/cmd_vel"].count == 0 and log.topics["/cmd_vel"].role == "cmd_vel"
        assert log.topics_by_role("imu") == ["/camera/imu"]
        assert log.start_ns == 1_000_001_000_000 and log.end_ns == 1_100_000_000_000
        msgs = list(log.messages())
        times = [m.log_time_ns for m in msgs]
        assert times == sorted(r[2] for r in recs)
        imu_msgs = [m for m in msgs if m.topic == "/camera/imu"]
        assert [m.decode().linear_acceleration.z for m in imu_msgs] == [9.81 + i for i in range(40)]
        assert [stamp_ns(m.decode().header) for m in imu_msgs] == [t - 1_000_000 for t in times if t in {m.log_time_ns for m in imu_msgs}]
        chatter = [m for m in msgs if m.topic == "/chatter"]
        assert chatter[0].decode().data == "hello" and chatter[0].msgtype == "std_msgs/msg/String"
        # topic filter and inclusive time bounds
        sub = list(log.messages(["/camera/imu"], start_ns=imu_msgs[3].log_time_ns, end_ns=imu_msgs[6].log_time_ns))
        assert [m.log_time_ns for m in sub] == [m.log_time_ns for m in imu_msgs[3:7]]
        with pytest.raises(BadInput, match="no such topic"):
            log.messages(["/nope"])


def test_ros2_folder_without_metadata_reads_storage(tmp_path: Path) -> None:
    p = write_log(tmp_path / "bag", "ros2-sqlite3", _records("ros2-sqlite3"))
    (p / "metadata.yaml").unlink()
    with open_log(p) as log:
        assert log.topics["/camera/imu"].count == 40 and len(list(log.messages())) == 51


def test_ros2_metadata_mismatch_falls_back_to_storage(tmp_path: Path) -> None:
    """metadata.yaml whose QoS disagrees with the storage (rosbags then yields nothing)."""
    p = write_log(tmp_path / "bag", "ros2-mcap", _records("ros2-mcap"))
    meta = (p / "metadata.yaml").read_text()
    import yaml

    doc = yaml.safe_load(meta)
    written = doc["rosbag2_bagfile_information"]["topics_with_message_count"]
    assert [t["topic_metadata"]["offered_qos_profiles"] for t in written] == [[], [], []]  # written empty
    for t in doc["rosbag2_bagfile_information"]["topics_with_message_count"]:
        t["topic_metadata"]["offered_qos_profiles"] = [
            {"history": 3, "depth": 0, "reliability": 1, "durability": 2, "deadline": {"sec": 0, "nsec": 0},
             "lifespan": {"sec": 0, "nsec": 0}, "liveliness": 1, "liveliness_lease_duration": {"sec": 0, "nsec": 0},
             "avoid_ros_namespace_conventions": False}
        ]
    (p / "metadata.yaml").write_text(yaml.safe_dump(doc))
    from rosbags.highlevel import AnyReader

    with AnyReader([p], default_typestore=default_typestore("ros2")) as r:
        direct = sum(1 for _ in r.messages())
    with open_log(p) as log:
        assert len(list(log.messages())) == 51
    assert direct == 0  # rosbags alone yields nothing here: the fallback is what reads the 51


def test_damaged_synthetic_logs(tmp_path: Path) -> None:
    p = write_log(tmp_path / "log", "mcap-ros2", _records("mcap-ros2"))
    data = p.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    with pytest.raises(BadInput, match="truncated"):
        open_log(tmp_path / "cut.mcap")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(BadInput, match="empty file"):
        open_log(tmp_path / "empty.mcap")
    (tmp_path / "junk.bin").write_bytes(b"hello world, not a log")
    with pytest.raises(BadInput, match="unknown format"):
        open_log(tmp_path / "junk.bin")
    b = write_log(tmp_path / "bag1", "ros1", _records("ros1"))
    raw = b.read_bytes()
    (tmp_path / "cut.bag").write_bytes(raw[: int(len(raw) * 0.6)])
    with pytest.raises(BadInput, match="truncated or damaged"):
        open_log(tmp_path / "cut.bag")
    with pytest.raises(BadInput, match="no such file"):
        open_log(tmp_path / "missing.bag")
    shutil.copy(b, tmp_path / "copy.bag")
    with open_log(tmp_path / "copy.bag") as log:
        assert log.message_count == 51


def test_undecodable_encoding_streams_raw_but_decode_fails(tmp_path: Path) -> None:
    from mcap.writer import Writer

    p = tmp_path / "json.mcap"
    with p.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="t")
        sid = w.register_schema("Thing", "jsonschema", b"{}")
        cid = w.register_channel("/things", "json", sid)
        w.add_message(cid, log_time=5, data=b'{"a": 1}', publish_time=5)
        w.finish()
    with open_log(p) as log:
        (m,) = list(log.messages())
        assert m.raw == b'{"a": 1}' and m.msgtype == "Thing"
        with pytest.raises(BadInput, match="json"):
            m.decode()


def test_info_cli_on_synthetic_log(tmp_path: Path) -> None:
    import json

    from mavtool.cli import cli

    p = write_log(tmp_path / "log", "mcap-ros2", _records("mcap-ros2"))
    out = tmp_path / "info.json"
    res = CliRunner().invoke(cli, ["info", str(p), "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "/camera/imu" in res.output and "header stamps" in res.output
    doc = json.loads(out.read_text())
    imu = next(t for t in doc["topics"] if t["name"] == "/camera/imu")
    assert imu["count"] == 40 and imu["role"] == "imu"
    assert imu["rate_hz"] == pytest.approx(200.0)  # 39 intervals of 5 ms
    assert imu["first"] == pytest.approx(1000.001) and doc["kind"] == "mcap"
    assert doc["duration"] == pytest.approx(100.0 - 0.001)


@pytest.mark.parametrize("compression", [None, "bz2", "lz4"])
def test_ros1_chunks_overlapping_in_time_stream_in_order(tmp_path: Path, compression: str | None) -> None:
    """A bag written topic after topic (chunks overlap in time) streams like rosbags, in time order."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Writer as Writer1

    store = store_for("ros1")
    path = tmp_path / "overlap.bag"
    w = Writer1(path)
    w.chunk_threshold = 600
    if compression:
        w.set_compression(getattr(Writer1.CompressionFormat, compression.upper()))
    with w:
        for k, topic in enumerate(("/a", "/b", "/c")):
            conn = w.add_connection(topic, "std_msgs/msg/String", typestore=store)
            for i in range(120):
                msg = make_msg(store, "std_msgs/msg/String", data=f"{topic}{i}")
                w.write(conn, 1_000 + 10 * i + k, store.serialize_ros1(msg, "std_msgs/msg/String"))
    with AnyReader([path], default_typestore=store) as r:
        assert len({c.topic for c in r.connections}) == 3
        ref = [(c.topic, t, bytes(raw)) for c, t, raw in r.messages()]
    with open_log(path) as log:
        got = [(m.topic, m.log_time_ns, bytes(m.raw)) for m in log.messages()]
        some = [m.decode().data for m in log.messages(["/b"], start_ns=1_501, end_ns=1_601)]
    assert got == ref and len(got) == 360
    assert [t for _, t, _ in got] == sorted(t for _, t, _ in got)
    assert some == [f"/b{i}" for i in range(50, 61)]


@pytest.mark.parametrize("profile", ["ros2", ""])
def test_mcap_metadata_records(tmp_path: Path, profile: str) -> None:
    from mcap.writer import Writer

    store = store_for("mcap-ros2")
    p = tmp_path / "meta.mcap"
    with p.open("wb") as f:
        w = Writer(f)
        w.start(profile=profile, library="t")
        text = store.generate_msgdef("std_msgs/msg/String", ros_version=2)[0]
        cid = w.register_channel("/s", "cdr", w.register_schema("std_msgs/msg/String", "ros2msg", text.encode()))
        w.add_message(cid, log_time=7, data=bytes(store.serialize_cdr(make_msg(store, "std_msgs/msg/String", data="x"), "std_msgs/msg/String")), publish_time=7)
        w.add_metadata("flight", {"pilot": "ana", "site": "hall"})
        w.add_metadata("calib", {"fx": "212.13645"})
        w.finish()
    with open_log(p) as log:
        assert log.metadata() == {"flight": {"pilot": "ana", "site": "hall"}, "calib": {"fx": "212.13645"}}
        assert [m.decode().data for m in log.messages()] == ["x"]
