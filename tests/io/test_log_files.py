"""The real bags and MCAP files in ../shared/data/logs and trajectories read with their reference
counts (PROVENANCE.md), or fail with one clear line naming the file and the problem."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from mavtool.errors import BadInput
from mavtool.io.log import open_log

R2 = "logs/ros2"
PY = f"{R2}/rosbag2_py/test/resources"
TESTS = f"{R2}/rosbag2_tests/resources"
CPP = f"{R2}/rosbag2_cpp/test/rosbag2_cpp/bags"

#: path under shared data -> (kind, total messages, {topic: count} subset)
GOOD = {
    "logs/ros1/example.bag": ("ros1", 8647, {"/tf": 2688, "/turtle1/pose": 1344, "/turtle1/cmd_vel": 357}),
    "logs/ros1/example-bz2.bag": ("ros1", 8647, {"/tf": 2688}),
    "logs/ros1/example-lz4.bag": ("ros1", 8647, {"/tf": 2688}),
    "logs/ros1/example-unsorted-chunks.bag": ("ros1", 3, {"foo": 3}),
    "logs/ros1/no-messages.bag": ("ros1", 0, {}),
    f"{PY}/mcap/talker": ("ros2", 20, {"/rosout": 10, "/topic": 10, "/parameter_events": 0}),
    f"{PY}/sqlite3/talker": ("ros2", 20, {"/rosout": 10, "/topic": 10}),
    f"{PY}/mcap/talker/talker.mcap": ("mcap", 20, {"/topic": 10}),
    f"{PY}/sqlite3/talker/talker.db3": ("ros2", 20, {"/topic": 10}),
    f"{TESTS}/mcap/cdr_test": ("ros2", 7, {"/array_topic": 4, "/test_topic": 3}),
    f"{TESTS}/sqlite3/cdr_test": ("ros2", 7, {"/array_topic": 4, "/test_topic": 3}),
    f"{PY}/mcap/wbag": ("ros2", 6074, {}),
    f"{PY}/mcap/reindex_test_bags/multiple_files": ("ros2", None, {}),
    f"{PY}/sqlite3/reindex_test_bags/multiple_files": ("ros2", None, {}),
    f"{R2}/ros2bag/test/resources/empty_bag": ("ros2", 0, {"/rosout": 0}),
    f"{R2}/rosbag2_transport/test/resources/mcap/test_bag_for_seek": ("ros2", 5, {"topic1": 5}),
    f"{CPP}/only_services.mcap": ("mcap", None, {}),
    f"{CPP}/only_topics.mcap": ("mcap", None, {}),
    f"{CPP}/topics_and_services.mcap": ("mcap", None, {}),
    f"{CPP}/topics_and_services.db3": ("ros2", None, {}),
    "trajectories/ROS_example.bag": ("ros1", 26566, {"groundtruth": 12765, "ORB-SLAM": 8362, "S-PTAM": 5439}),
    "trajectories/tf_example.bag": ("ros1", 518, {"/tf": 517, "/tf_static": 1}),
    "trajectories/tf_example": ("ros2", 518, {"/tf": 517, "/tf_static": 1}),
    "trajectories/nav2_turtlebot.mcap": ("mcap", 8197, {"/odom": 2639, "/amcl_pose": 135, "/tf": 5422, "/tf_static": 1}),
}

#: damaged input -> words the one-line problem must contain
BAD = {
    "logs/ros1/empty-file.bag": "empty file",
    "logs/damaged/trunc.bag": "truncated",
    "logs/damaged/unindexed.bag": "not indexed",
    "logs/damaged/trunc.mcap": "truncated",
    f"{TESTS}/mcap/wrong_rmw_test": "serialization format",
}


def _independent_count(path: Path) -> Counter:
    """Messages per topic counted without mavtool: the mcap stream reader or sqlite3."""
    import sqlite3

    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    files = sorted(path.glob("*.mcap")) + sorted(path.glob("*.db3")) if path.is_dir() else [path]
    counts: Counter = Counter()
    for f in files:
        if f.suffix == ".mcap":
            topics = {}
            with f.open("rb") as fh:
                for rec in StreamReader(fh).records:
                    if isinstance(rec, Channel):
                        topics[rec.id] = rec.topic
                    elif isinstance(rec, Message):
                        counts[topics[rec.channel_id]] += 1
        else:
            con = sqlite3.connect(f"file:{f}?mode=ro&immutable=1", uri=True)
            q = "SELECT topics.name, COUNT(*) FROM messages JOIN topics ON topics.id = messages.topic_id GROUP BY topics.name"
            counts.update(dict(con.execute(q).fetchall()))
            con.close()
    return counts


@pytest.mark.parametrize("rel", list(GOOD))
def test_log_reads_with_reference_counts(rel: str, shared_data: Path) -> None:
    kind, total, subset = GOOD[rel]
    path = shared_data / rel
    with open_log(path) as log:
        assert log.kind == kind
        stream = [(m.topic, m.log_time_ns) for m in log.messages()]
        got = Counter(topic for topic, _ in stream)
        times = [t for _, t in stream]
        counts = {name: t.count for name, t in log.topics.items()}
        for t in log.topics.values():
            assert t.msgtype.count("/") in (0, 2), t.msgtype  # ROS 2 style names
            if t.count:
                assert t.first_ns is not None and t.last_ns is not None and t.first_ns <= t.last_ns
    assert times == sorted(times)
    assert {k: v for k, v in counts.items() if v} == dict(got)
    if total is not None:
        assert sum(got.values()) == total
    for name, n in subset.items():
        assert counts[name] == n
    if kind != "ros1":
        assert dict(got) == dict(_independent_count(path))


def test_example_bag_has_12_connections_and_same_content_compressed(shared_data: Path) -> None:
    from rosbags.rosbag1 import Reader

    with Reader(shared_data / "logs/ros1/example.bag") as r:
        assert len(r.connections) == 12
    first = {}
    for name in ("example.bag", "example-bz2.bag", "example-lz4.bag"):
        with open_log(shared_data / "logs/ros1" / name) as log:
            m = next(iter(log.messages(["/turtle1/pose"])))
            pose = m.decode()
            first[name] = (m.log_time_ns, pose.x, pose.y, pose.theta)
    assert len(set(first.values())) == 1


def test_reindex_case_counts_from_each_storage_file(shared_data: Path) -> None:
    for sub in ("mcap", "sqlite3"):
        folder = shared_data / PY / sub / "reindex_test_bags/multiple_files"
        per_file = [sum(_independent_count(f).values()) for f in sorted(folder.iterdir())]
        with open_log(folder) as log:
            assert log.message_count == sum(per_file) == 3177
            assert log.topics["/chatter"].msgtype == "std_msgs/msg/String"
            assert [m.decode().data for m in log.messages()] == ["test"] * 3177  # the test's publisher sends "test"


def test_empty_bag_inputs_are_not_modified(shared_data: Path) -> None:
    folder = shared_data / R2 / "ros2bag/test/resources/empty_bag"
    before = {p.name: (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest()) for p in folder.iterdir()}
    with open_log(folder) as log:
        assert log.message_count == 0 and list(log.messages()) == []
        assert set(log.topics) == {"/rosout", "/parameter_events"}
    after = {p.name: (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest()) for p in folder.iterdir()}
    assert before == after


def test_talker_messages_decode(shared_data: Path) -> None:
    for sub in ("mcap", "sqlite3"):
        with open_log(shared_data / PY / sub / "talker") as log:
            data = [m.decode().data for m in log.messages(["/topic"])]
        assert data == [f"Hello, world! {k}" for k in range(10)]  # rosbag2_py's talker, counting from 0


@pytest.mark.parametrize("rel", list(BAD))
def test_damaged_logs_raise_bad_input(rel: str, shared_data: Path) -> None:
    path = shared_data / rel
    with pytest.raises(BadInput) as err:
        open_log(path)
    assert BAD[rel] in err.value.problem
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


@pytest.mark.parametrize("rel", ["logs/damaged/trunc.bag", "logs/damaged/unindexed.bag", "logs/damaged/trunc.mcap", "logs/ros1/empty-file.bag"])
def test_info_cli_on_damaged_exits_3_with_one_line(rel: str, shared_data: Path) -> None:
    path = shared_data / rel
    proc = subprocess.run([sys.executable, "-m", "mavtool.cli", "info", str(path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 3
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert lines[0].startswith(f"mavtool: error: {path}: ") and BAD.get(rel, "truncated") in lines[0]


@pytest.mark.parametrize("rel", ["logs/ros1/example.bag", "logs/ros1/example-bz2.bag", "logs/ros1/example-unsorted-chunks.bag", "trajectories/tf_example.bag"])
def test_ros1_stream_equals_rosbags(rel: str, shared_data: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([shared_data / rel], default_typestore=get_typestore(Stores.ROS1_NOETIC)) as r:
        ref = [(c.topic, t, bytes(raw)) for c, t, raw in r.messages()]
    with open_log(shared_data / rel) as log:
        assert [(m.topic, m.log_time_ns, bytes(m.raw)) for m in log.messages()] == ref


def test_ros2_folder_whose_definitions_rosbags_cannot_parse(shared_data: Path, tmp_path: Path) -> None:
    """Service-event MCAP storage in a bag folder: rosbags fails on the srv definition, the mcap library reads it."""
    import shutil

    folder = tmp_path / "svc"
    folder.mkdir()
    shutil.copy(shared_data / CPP / "only_services.mcap", folder / "svc_0.mcap")
    topic = "{name: /add_two_ints/_service_event, type: example_interfaces/srv/AddTwoInts_Event, serialization_format: cdr, offered_qos_profiles: ''}"
    (folder / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  duration: {nanoseconds: 1}\n"
        "  starting_time: {nanoseconds_since_epoch: 0}\n  message_count: 12\n  topics_with_message_count:\n"
        f"  - message_count: 12\n    topic_metadata: {topic}\n  compression_format: ''\n  compression_mode: ''\n"
        "  relative_file_paths: [svc_0.mcap]\n  files: []\n"
    )
    with open_log(folder) as log:
        assert log.kind == "ros2" and log.message_count == 12
        assert len(list(log.messages())) == 12 == _independent_count(folder)["/add_two_ints/_service_event"]


def _every_log(root: Path) -> list[str]:
    logs = root / "logs"
    found = []
    for p in sorted(logs.rglob("*")):
        if "mcap_conformance" in p.parts:
            continue
        rel = str(p.relative_to(root))
        # bag folders: with metadata.yaml, or the reindex case (storage files without metadata)
        if (p.is_file() and p.suffix in (".bag", ".mcap", ".db3")) or (
            p.is_dir() and ((p / "metadata.yaml").is_file() or rel.endswith("reindex_test_bags/multiple_files"))
        ):
            found.append(rel)
    return found


def test_every_log_under_logs_reads_or_fails_clearly(shared_data: Path) -> None:
    """Every bag / MCAP / storage file / bag folder under logs/: reference counts, or one clear BadInput line."""
    rels = _every_log(shared_data)
    assert len(rels) >= 40
    for rel in rels:
        path = shared_data / rel
        if rel in BAD:
            with pytest.raises(BadInput) as err:
                open_log(path)
            assert BAD[rel] in err.value.problem and "\n" not in str(err.value)
            continue
        with open_log(path) as log:
            got = Counter(m.topic for m in log.messages())
            assert sum(t.count for t in log.topics.values()) == sum(got.values()), rel
        if path.suffix != ".bag":
            assert dict(got) == dict(_independent_count(path)), rel
        if rel in GOOD and GOOD[rel][1] is not None:
            assert sum(got.values()) == GOOD[rel][1], rel
