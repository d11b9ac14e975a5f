"""The log writer: MCAP records readable by the reference reader, chunk sorting, compressions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from mavtool.io.mcap_records import sorted_records
from mavtool.io.serialize import TYPESTORE
from mavtool.io.writer import LogWriter

T = TYPESTORE.types


def test_sorted_records_matches_python_reference() -> None:
    rng = np.random.default_rng(0)
    for trial in range(300):
        pieces = []
        for _ in range(int(rng.integers(1, 5))):
            n, L = int(rng.integers(1, 50)), int(rng.choice([5, 7, 7, 9, 31]))
            pieces.append(rng.integers(0, 255, (n, L), dtype=np.uint8))
        lengths = np.concatenate([np.full(p.shape[0], p.shape[1]) for p in pieces]).astype(np.int64)
        recs = [bytes(r) for p in pieces for r in p]
        order = rng.permutation(len(recs))
        ref = b"".join(recs[i] for i in order)
        assert sorted_records(pieces, order, lengths).tobytes() == ref, trial


def _accel(i: int) -> object:
    return T["geometry_msgs/msg/AccelStamped"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=7), frame_id="f" * (i % 5)),
        accel=T["geometry_msgs/msg/Accel"](
            linear=T["geometry_msgs/msg/Vector3"](x=float(i), y=0.0, z=0.0),
            angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=-float(i)),
        ),
    )


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_mcap_is_read_by_the_reference_readers(compression: str, tmp_path: Path) -> None:
    """Out-of-order writes, batches and single messages, several chunks: the mcap library and
    rosbags read every message back in log-time order with the summary's statistics."""
    out = tmp_path / "x.mcap"
    rng = np.random.default_rng(1)
    n = 5_000
    t_batch = np.sort(rng.integers(0, 10**10, n)).astype(np.int64)
    vals = rng.standard_normal((n, 6))
    with LogWriter(out, "mcap", compression, chunk_size=64 << 10) as w:  # type: ignore[arg-type]
        w.add_topic("/batch", "geometry_msgs/msg/AccelStamped")
        w.add_topic("/single", "geometry_msgs/msg/AccelStamped")
        for i in range(200, 0, -1):  # newest first
            w.write("/single", i * 5 * 10**7, _accel(i))
        w.write_fixed_batch("/batch", t_batch, t_batch, "imu", vals)
        w.add_metadata("info", {"k": "v"})
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == n + 200
        assert len(summary.chunk_indexes) >= 5  # ~500 kB of records in 64 kB chunks
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
        assert times == sorted(times) and len(times) == n + 200
        assert [m.name for m in reader.iter_metadata()] == ["info"]
    if compression != "zstd":
        return
    with AnyReader([out]) as r:
        got = {c.topic: 0 for c in r.connections}
        for conn, t, raw in r.messages():
            got[conn.topic] += 1
            if conn.topic == "/batch" and got[conn.topic] == 17:
                msg = r.deserialize(raw, conn.msgtype)
                k = int(np.searchsorted(t_batch, t))
                assert msg.accel.angular.z == vals[k, 5] and msg.header.frame_id == "imu"
        assert got == {"/batch": n, "/single": 200}
