"""Fuzzing the log readers: ``open_log``, every message streamed and decoded (images too),
the summary of ``mavtool info``, a pose topic and TF chains, on mutated valid logs of each format.

Seeds (written here with :class:`~mavtool.io.writer.LogWriter`, the mcap library and rosbags):
MCAP chunked (zstd, lz4, uncompressed), unchunked, unindexed, ros1-encoded; ROS 1 bags (lz4,
uncompressed, bz2 chunks); ROS 2 sqlite3 (bare .db3 and folder) and mcap storage, and their
metadata.yaml. Mutations: truncation at every top-level record boundary, and (hypothesis)
truncation anywhere, flipped bytes, lying length / offset / count fields, dropped or repeated
records. Only BadInput (one line) may come out; an accepted log streams its messages in
log-time order and its poses keep the promises of :func:`tests.io.fuzzing.check_trajectory`.
The address space is capped, so a reader that believes a lying length and allocates
gigabytes fails.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavtool.errors import BadInput
from mavtool.io.log import open_log
from tests.io import fuzzing

FUZZ = settings(max_examples=300, derandomize=True, database=None, deadline=None,
                suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module")
def target() -> Iterator[fuzzing.LogTarget]:
    with fuzzing.scratch_dir() as scratch, fuzzing.memory_ceiling():
        yield fuzzing.LogTarget(fuzzing.log_seeds(scratch / "seeds"), scratch / "logs")


@FUZZ
@given(data=st.data())
def test_mutated_logs_read_or_give_bad_input(target: fuzzing.LogTarget, data: st.DataObject) -> None:
    seed = data.draw(st.sampled_from(target.seeds), label="seed")
    ops = data.draw(fuzzing.ops_strategy(seed), label="ops")
    assert target.run(seed, fuzzing.apply_ops(seed, ops)) in (fuzzing.ACCEPTED, fuzzing.REJECTED)


@pytest.mark.parametrize("kind", fuzzing.LOG_KINDS)
def test_truncation_at_every_record_boundary(target: fuzzing.LogTarget, kind: str) -> None:
    """The seed reads; cut at each of its top-level records (lines of metadata.yaml), it reads or gives BadInput."""
    seed = next(s for s in target.seeds if s.name == kind)
    assert target.run(seed, fuzzing.Case(seed.data)) == fuzzing.ACCEPTED
    cuts = seed.context.get("top") or seed.boundaries
    outcomes = [target.run(seed, fuzzing.Case(seed.data[:b])) for b in cuts if b < len(seed.data)]
    assert fuzzing.REJECTED in outcomes  # at least the empty file


def _seed(target: fuzzing.LogTarget, kind: str) -> fuzzing.Seed:
    return next(s for s in target.seeds if s.name == kind)


def test_random_bytes_named_bag_say_what_is_wrong(tmp_path: Path) -> None:
    p = tmp_path / "x.bag"
    p.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(BadInput) as exc:
        open_log(p)
    assert str(exc.value) == f"{p}: not a ROS 1 bag (bad header: it starts with {bytes(range(13))!r}, not '#ROSBAG V2.0')"
    p.write_bytes(b"#ROSBAG V1.2\n" + bytes(100))
    with pytest.raises(BadInput, match=r"ROS 1 bag of version '1\.2': only version 2\.0 is supported"):
        open_log(p)
    for suffix, problem in ((".db3", "not a ROS 2 sqlite3 storage file (no SQLite header)"),
                            (".mcap", "not an MCAP file (bad magic at start)"),
                            (".bin", "not a ROS 1 bag, ROS 2 bag or MCAP file (unknown format)")):
        q = tmp_path / f"x{suffix}"
        q.write_bytes(bytes(range(256)) * 8)
        with pytest.raises(BadInput) as exc:
            open_log(q)
        assert str(exc.value) == f"{q}: {problem}"


def _index_page(seed: fuzzing.Seed) -> int:
    """Byte offset of the (leaf) page of the timestamp index in the seed's sqlite3 storage."""
    db = next(seed.context["folder"].glob("*.db3"))
    con = sqlite3.connect(f"file:{db}?mode=ro&immutable=1", uri=True)
    try:
        (root,) = con.execute("SELECT rootpage FROM sqlite_master WHERE name = 'timestamp_idx'").fetchone()
    finally:
        con.close()
    start = (root - 1) * int.from_bytes(seed.data[16:18], "big")
    assert seed.data[start] == 10  # a leaf index page
    return start


def test_time_order_broken_by_a_damaged_sqlite_index_is_bad_input(target: fuzzing.LogTarget) -> None:
    """Two cells of the timestamp index swapped: sqlite yields rows out of order without noticing."""
    seed = _seed(target, "ros2-sqlite3")
    data = bytearray(seed.data)
    ptr = _index_page(seed) + 8
    data[ptr : ptr + 2], data[ptr + 2 : ptr + 4] = data[ptr + 2 : ptr + 4], data[ptr : ptr + 2]
    path = target._path(seed, bytes(data))
    with open_log(path) as log, pytest.raises(BadInput, match="its time order is broken"):
        for _ in log.messages():
            pass


def test_malformed_sqlite_storage_is_bad_input(target: fuzzing.LogTarget) -> None:
    """Flipped bytes across the index page: every outcome a read or BadInput (not apsw's / sqlite3's
    errors), and some refused."""
    seed = _seed(target, "ros2-sqlite3")
    start = _index_page(seed)
    page = int.from_bytes(seed.data[16:18], "big")
    outcomes = []
    for k in range(start, start + page, 61):
        data = seed.data[:k] + bytes([seed.data[k] ^ 0xA5]) + seed.data[k + 1 :]
        outcomes.append(target.run(seed, fuzzing.Case(data)))
    assert fuzzing.REJECTED in outcomes


def test_mcap_log_time_beyond_int64_is_bad_input(target: fuzzing.LogTarget) -> None:
    """A message-index time of 2^64 - 1 (a lying uint64): refused at open, not an OverflowError later."""
    seed = _seed(target, "mcap-lib-zstd")
    top = seed.context["top"]
    at = next(b for b in top if seed.data[b] == 0x07 and b + 9 < len(seed.data))  # a MessageIndex record
    data = bytearray(seed.data)
    data[at + 15 : at + 23] = (2**64 - 1).to_bytes(8, "little")  # op, length, channel, entries length, time
    with pytest.raises(BadInput, match="beyond int64 nanoseconds"):
        open_log(target._path(seed, bytes(data)))
