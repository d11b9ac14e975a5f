"""Writing ROS 1 bags, ROS 2 bags and MCAP files through one interface, atomically.

:class:`LogWriter` ``(path, fmt, compression)`` with ``add_topic`` / ``write`` /
``write_fixed_batch`` / ``add_metadata`` / ``close``:

- ``mcap``: a plain MCAP file (profile ``ros2``, ``ros2msg`` schemas generated from
  rosbags' ROS 2 Humble typestore, CDR payloads), chunked (zstd or lz4), with message
  indexes, chunk indexes, statistics, metadata records and summary offsets. The records
  are written by this module, following the MCAP specification, so that a batch of
  fixed-layout messages (millions of IMU samples) is laid out with numpy in one go.
- ``ros1``: rosbags' ``rosbag1.Writer`` with lz4 (or bz2) chunks; payloads are ROS 1
  serialised (rosbags' CDR -> ROS 1 conversion, or the vectorised fixed layout).
- ``ros2``: rosbags' ``rosbag2.Writer``, storage ``mcap`` with zstd chunk compression,
  bag version 9; metadata goes to ``custom_data`` in ``metadata.yaml``.

The output appears only at ``close()``: everything is written to a temporary name beside
the destination and renamed into place (an existing output is replaced). ``abort()`` or an
exception inside ``with`` leaves no debris.

Messages are rosbags message objects of the ROS 2 typestore (``TYPESTORE``) or already
CDR-serialised bytes. Times are int64 nanoseconds (log time = publish time).
"""

from __future__ import annotations

import itertools
import os
import shutil
import struct
import zlib
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.msg import get_types_from_msg

from mavtool import __version__
from mavtool.io.output import defer, make_dirs, register_temp

Format = Literal["mcap", "ros1", "ros2"]
Compression = Literal["zstd", "lz4", "none"]

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
"""The ROS 2 typestore every message is built with."""

_TS1 = get_typestore(Stores.ROS1_NOETIC)
if "tf2_msgs/msg/TFMessage" not in _TS1.types:
    _TS1.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))

MAGIC = b"\x89MCAP0\r\n"


def to_ros1(obj: Any) -> Any:
    """The ROS 1 (Noetic typestore) twin of a ROS 2 message object: fields matched by name
    (case-insensitive: CameraInfo's d/D), fields ROS 1 lacks dropped, Header.seq = 0."""
    from dataclasses import fields

    cls: Any = _TS1.types[obj.__msgtype__]
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        src = f.name if hasattr(obj, f.name) else f.name.lower()
        if not hasattr(obj, src):
            kwargs[f.name] = 0  # Header.seq
            continue
        val = getattr(obj, src)
        if hasattr(val, "__msgtype__"):
            val = to_ros1(val)
        elif isinstance(val, list) and val and hasattr(val[0], "__msgtype__"):
            val = [to_ros1(v) for v in val]
        kwargs[f.name] = val
    return cls(**kwargs)


# --------------------------------------------------------------------------------------
# fixed-layout messages: header + optional child_frame_id + float64 fields, vectorised
# --------------------------------------------------------------------------------------
def _cdr_str(s: str) -> bytes:
    b = s.encode() + b"\x00"
    return struct.pack("<I", len(b)) + b


def fixed_layout_payloads(
    family: Literal["cdr", "ros1"],
    stamp_ns: NDArray[np.int64],
    frame_id: str,
    values: NDArray[np.float64],
    child_frame_id: str | None = None,
) -> NDArray[np.uint8]:
    """(n, size) uint8 payloads of messages laid out as ``std_msgs/Header header``, optionally
    ``string child_frame_id``, then ``m`` float64 fields (Imu, PoseStamped, AccelStamped, Odometry).

    ``values`` (n, m) in the field order of the message definition. CDR: little-endian with
    the 4-byte encapsulation header and 8-byte alignment of doubles; ROS 1: packed, seq 0.
    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    n, m = values.shape
    sec = (stamp_ns // 1_000_000_000).astype("<i4")
    nsec = (stamp_ns % 1_000_000_000).astype("<u4")
    if family == "cdr":
        prefix = bytearray(b"\x00\x01\x00\x00") + b"\x00" * 8 + _cdr_str(frame_id)
        if child_frame_id is not None:
            prefix += b"\x00" * ((-(len(prefix) - 4)) % 4) + _cdr_str(child_frame_id)
        prefix += b"\x00" * ((-(len(prefix) - 4)) % 8)
        stamp_at = 4
    else:
        fid = frame_id.encode()
        prefix = bytearray(b"\x00" * 12) + struct.pack("<I", len(fid)) + fid
        if child_frame_id is not None:
            cid = child_frame_id.encode()
            prefix += struct.pack("<I", len(cid)) + cid
        stamp_at = 4
    k = len(prefix)
    out = np.empty((n, k + 8 * m), dtype=np.uint8)
    out[:, :k] = np.frombuffer(bytes(prefix), dtype=np.uint8)
    out[:, stamp_at : stamp_at + 4] = sec.view(np.uint8).reshape(n, 4)
    out[:, stamp_at + 4 : stamp_at + 8] = nsec.view(np.uint8).reshape(n, 4)
    out[:, k:] = np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(n, 8 * m)
    return out


# --------------------------------------------------------------------------------------
# MCAP records (specification: https://mcap.dev/spec)
# --------------------------------------------------------------------------------------
def _s(s: str) -> bytes:
    b = s.encode()
    return struct.pack("<I", len(b)) + b


def _map_ss(d: dict[str, str]) -> bytes:
    body = b"".join(_s(k) + _s(v) for k, v in sorted(d.items()))
    return struct.pack("<I", len(body)) + body


def _record(op: int, content: bytes) -> bytes:
    return struct.pack("<BQ", op, len(content)) + content


_MSG_HEADER = 1 + 8 + 2 + 4 + 8 + 8


def _identity(data: bytes | bytearray | memoryview) -> bytes:
    return bytes(data)


def _sorted_records(
    pieces: Sequence[NDArray[np.uint8]], order: NDArray[np.int64], lengths: NDArray[np.int64]
) -> NDArray[np.uint8]:
    """The records of ``pieces`` ((n_i, L_i) uint8 arrays, concatenated) in the order ``order``, as bytes.

    Records of the most common length are moved as rows (one fancy-index copy); the others,
    when few, are spliced in with slices; otherwise a byte-level gather.
    """
    n = len(order)
    vals, counts = np.unique(lengths, return_counts=True)
    L = int(vals[np.argmax(counts)])
    major = lengths == L
    n_minor = int(n - major.sum())
    lengths_sorted = lengths[order]
    if n_minor <= 2000:
        rows = np.concatenate([p for p in pieces if p.shape[1] == L])
        rank = np.cumsum(major) - 1
        major_rows = rank[order[major[order]]]  # rows of the major records in output order
        if n_minor == 0:
            out_block: NDArray[np.uint8] = rows[major_rows].reshape(-1)
            return out_block
        flat = np.concatenate([p.reshape(-1) for p in pieces if p.shape[1] != L])
        minor_starts = np.concatenate([[0], np.cumsum(lengths[~major])[:-1]])
        minor_index = np.cumsum(~major) - 1  # position of each minor record in ``flat``
        out = np.empty(int(lengths.sum()), dtype=np.uint8)
        out_starts = np.concatenate([[0], np.cumsum(lengths_sorted)[:-1]])
        prev_pos, prev_major = 0, 0
        for k, pos in enumerate(np.flatnonzero(lengths_sorted != L).tolist()):
            n_major = pos - k - prev_major  # major records between the previous minor one and this
            if n_major:
                o = int(out_starts[prev_pos])
                out[o : o + n_major * L] = rows[major_rows[prev_major : prev_major + n_major]].reshape(-1)
            prev_major += n_major
            src = int(order[pos])
            a = int(minor_starts[minor_index[src]])
            o = int(out_starts[pos])
            out[o : o + int(lengths[src])] = flat[a : a + int(lengths[src])]
            prev_pos = pos + 1
        if prev_major < len(major_rows):
            o = int(out_starts[prev_pos])
            out[o:] = rows[major_rows[prev_major:]].reshape(-1)
        return out
    flat = np.concatenate([p.reshape(-1) for p in pieces])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])[order]
    new_starts = np.concatenate([[0], np.cumsum(lengths_sorted)[:-1]])
    idx = np.repeat(starts - new_starts, lengths_sorted)
    idx += np.arange(int(lengths_sorted.sum()), dtype=np.int64)
    return flat[idx]


class _McapFile:
    """A chunked, indexed MCAP writer with vectorised batches of fixed-size messages."""

    def __init__(self, path: Path, compression: Compression, chunk_size: int = 4 << 20) -> None:
        self.fh = open(path, "wb")  # closed in finish() / abort()
        self.compression = compression
        self.chunk_size = chunk_size
        self.schemas: dict[str, int] = {}
        self.schema_records: list[bytes] = []
        self.channel_records: list[bytes] = []
        self.counts: dict[int, int] = {}
        self.chunk_indexes: list[bytes] = []
        self.metadata_indexes: list[bytes] = []
        self.t_min = 2**63 - 1
        self.t_max = 0
        # pending messages: (log times (n,), channel ids (n,), records (n, L) uint8)
        self.pending: list[tuple[NDArray[np.int64], NDArray[np.uint16], NDArray[np.uint8]]] = []
        self.pending_bytes = 0
        self.n_metadata = 0
        if compression == "zstd":
            import zstandard

            self._compress = zstandard.ZstdCompressor(level=1).compress
        elif compression == "lz4":
            import lz4.frame

            self._compress = lz4.frame.compress
        else:
            self._compress = _identity
        self.fh.write(MAGIC)
        self.fh.write(_record(0x01, _s("ros2") + _s(f"mavtool {__version__}")))

    def add_channel(self, topic: str, msgtype: str, msgdef: str) -> int:
        if msgtype not in self.schemas:
            sid = len(self.schemas) + 1
            self.schemas[msgtype] = sid
            data = msgdef.encode()
            rec = _record(0x03, struct.pack("<H", sid) + _s(msgtype) + _s("ros2msg") + struct.pack("<I", len(data)) + data)
            self.schema_records.append(rec)
            self.fh.write(rec)
        cid = len(self.channel_records) + 1
        rec = _record(0x04, struct.pack("<HH", cid, self.schemas[msgtype]) + _s(topic) + _s("cdr") + _map_ss({}))
        self.channel_records.append(rec)
        self.fh.write(rec)
        self.counts[cid] = 0
        return cid

    def add_batch(self, cid: int, t_ns: NDArray[np.int64], payloads: NDArray[np.uint8]) -> None:
        n, k = payloads.shape
        if n == 0:
            return
        rec = np.empty((n, _MSG_HEADER + k), dtype=np.uint8)
        rec[:, 0] = 0x05
        rec[:, 1:9] = np.full(n, 2 + 4 + 8 + 8 + k, dtype="<u8").view(np.uint8).reshape(n, 8)
        rec[:, 9:11] = np.full(n, cid, dtype="<u2").view(np.uint8).reshape(n, 2)
        seq = (self.counts[cid] + np.arange(n)).astype("<u4")
        rec[:, 11:15] = seq.view(np.uint8).reshape(n, 4)
        tt = np.asarray(t_ns, dtype="<u8")
        rec[:, 15:23] = tt.view(np.uint8).reshape(n, 8)
        rec[:, 23:31] = rec[:, 15:23]
        rec[:, 31:] = payloads
        self.counts[cid] += n
        self.pending.append((np.asarray(t_ns, dtype=np.int64), np.full(n, cid, dtype=np.uint16), rec))
        self.pending_bytes += rec.nbytes
        if self.pending_bytes >= 4 * self.chunk_size:
            self.flush()

    def add_message(self, cid: int, t_ns: int, data: bytes) -> None:
        self.add_batch(cid, np.array([t_ns], dtype=np.int64), np.frombuffer(data, dtype=np.uint8)[None, :])

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset = self.fh.tell()
        rec = _record(0x0C, _s(name) + _map_ss(data))
        self.fh.write(rec)
        self.metadata_indexes.append(_record(0x0D, struct.pack("<QQ", offset, len(rec)) + _s(name)))
        self.n_metadata += 1

    def flush(self) -> None:
        """Sort the pending messages by log time and write them as chunks of ~chunk_size bytes."""
        if not self.pending:
            return
        times = np.concatenate([p[0] for p in self.pending])
        chans = np.concatenate([p[1] for p in self.pending])
        lengths = np.concatenate([np.full(p[2].shape[0], p[2].shape[1], dtype=np.int64) for p in self.pending])
        pieces = [p[2] for p in self.pending]
        self.pending = []
        self.pending_bytes = 0
        order = np.argsort(times, kind="stable")
        if np.any(order[1:] < order[:-1]):
            times, chans = times[order], chans[order]
            flat = _sorted_records(pieces, order, lengths)
            lengths = lengths[order]
        else:
            flat = np.concatenate([p.reshape(-1) for p in pieces])
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        ends = starts + lengths
        # chunk boundaries: a new chunk whenever the running size passes a multiple of chunk_size
        bounds = [0]
        limit = self.chunk_size
        cut = np.searchsorted(ends, limit, side="left")
        while cut < len(ends) - 1:
            bounds.append(int(cut) + 1)
            limit = int(ends[cut]) + self.chunk_size
            cut = np.searchsorted(ends, limit, side="left")
        bounds.append(len(ends))
        for a, b in itertools.pairwise(bounds):
            if b > a:
                self._write_chunk(times[a:b], chans[a:b], flat[starts[a] : ends[b - 1]], starts[a:b] - starts[a])

    def _write_chunk(
        self, times: NDArray[np.int64], chans: NDArray[np.uint16], data_arr: NDArray[np.uint8], offs: NDArray[np.int64]
    ) -> None:
        data = np.ascontiguousarray(data_arr).data
        comp = self._compress(data)
        t0, t1 = int(times.min()), int(times.max())
        self.t_min, self.t_max = min(self.t_min, t0), max(self.t_max, t1)
        compression = "" if self.compression == "none" else self.compression
        chunk_start = self.fh.tell()
        content = struct.pack("<QQQI", t0, t1, len(data), zlib.crc32(data)) + _s(compression)
        self.fh.write(struct.pack("<BQ", 0x06, len(content) + 8 + len(comp)))
        self.fh.write(content + struct.pack("<Q", len(comp)))
        self.fh.write(comp)
        chunk_end = self.fh.tell()
        index_offsets: list[tuple[int, int]] = []
        for cid in np.unique(chans):
            sel = chans == cid
            pairs = np.stack([times[sel].astype("<u8"), offs[sel].astype("<u8")], axis=1).tobytes()
            index_offsets.append((int(cid), self.fh.tell()))
            self.fh.write(_record(0x07, struct.pack("<HI", int(cid), len(pairs)) + pairs))
        mi_len = self.fh.tell() - chunk_end
        offsets_map = b"".join(struct.pack("<HQ", c, o) for c, o in index_offsets)
        self.chunk_indexes.append(
            _record(
                0x08,
                struct.pack("<QQQQ", t0, t1, chunk_start, chunk_end - chunk_start)
                + struct.pack("<I", len(offsets_map))
                + offsets_map
                + struct.pack("<Q", mi_len)
                + _s(compression)
                + struct.pack("<QQ", len(comp), len(data)),
            )
        )

    def finish(self) -> None:
        self.flush()
        fh = self.fh
        fh.write(_record(0x0F, struct.pack("<I", 0)))
        summary_start = fh.tell()
        groups: list[tuple[int, int, int]] = []

        def group(op: int, records: Sequence[bytes]) -> None:
            if records:
                start = fh.tell()
                for r in records:
                    fh.write(r)
                groups.append((op, start, fh.tell() - start))

        group(0x03, self.schema_records)
        group(0x04, self.channel_records)
        t_min = self.t_min if self.t_max >= self.t_min else 0
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in sorted(self.counts.items()))
        stats = struct.pack(
            "<QHIIIIQQ",
            sum(self.counts.values()),
            len(self.schema_records),
            len(self.channel_records),
            0,
            self.n_metadata,
            len(self.chunk_indexes),
            t_min,
            self.t_max,
        ) + struct.pack("<I", len(counts)) + counts
        group(0x0B, [_record(0x0B, stats)])
        group(0x08, self.chunk_indexes)
        group(0x0D, self.metadata_indexes)
        offsets_start = fh.tell()
        for op, start, length in groups:
            fh.write(_record(0x0E, struct.pack("<BQQ", op, start, length)))
        fh.write(_record(0x02, struct.pack("<QQI", summary_start, offsets_start, 0)))
        fh.write(MAGIC)
        fh.close()

    def abort(self) -> None:
        self.fh.close()


# --------------------------------------------------------------------------------------
# the writer
# --------------------------------------------------------------------------------------
def check_output_path(path: Path, fmt: Format) -> None:
    """Refuse to replace something that is not a log of this kind (ValueError).

    An existing file may be replaced by an MCAP file or a ROS 1 bag; an existing folder only by a
    ROS 2 bag, and only when it is one (it holds ``metadata.yaml`` or nothing).
    """
    if path.is_dir():
        if fmt != "ros2":
            raise ValueError(f"{path} is a folder; a {fmt} log is a file")
        entries = {p.name for p in path.iterdir()}
        if entries and "metadata.yaml" not in entries:
            raise ValueError(f"{path} is a folder that is not a ROS 2 bag; not replacing it")
    elif path.exists() and fmt == "ros2":
        raise ValueError(f"{path} is a file; a ROS 2 bag is a folder")


class LogWriter:
    """Write one log in ``fmt`` ('mcap' | 'ros1' | 'ros2') to ``path``, atomically at ``close()``."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        fmt: Format = "mcap",
        compression: Compression | None = None,
        chunk_size: int = 4 << 20,
    ) -> None:
        """``compression``: None = zstd (lz4 for ROS 1); ``chunk_size``: MCAP chunk size target, bytes."""
        if fmt not in ("mcap", "ros1", "ros2"):
            raise ValueError(f"unknown log format {fmt!r}")
        self.path = Path(path)
        check_output_path(self.path, fmt)
        self.fmt: Format = fmt
        self.compression: Compression = compression or ("lz4" if fmt == "ros1" else "zstd")
        make_dirs(self.path.parent)
        self.tmp = self.path.parent / f".{self.path.name}.{os.getpid()}.tmp{self.path.suffix}"
        self._remove(self.tmp)
        register_temp(self.tmp)  # removed by the command's transaction if it fails
        if fmt == "ros2":  # the bag directory keeps its final name inside a temporary parent
            self.tmp.mkdir()
            self._tmp_parent: Path | None = self.tmp
            self.tmp = self.tmp / self.path.name
        else:
            self._tmp_parent = None
        self.topics: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self._conn: dict[str, Any] = {}
        self._closed = False
        self._moved = False
        self._ros2_meta: dict[str, str] = {}
        self._mcap: _McapFile | None = None
        self._bag: Any = None
        if fmt == "mcap":
            self._mcap = _McapFile(self.tmp, self.compression, chunk_size)
        elif fmt == "ros1":
            from rosbags.rosbag1 import Writer as Writer1

            self._bag = Writer1(self.tmp)
            if self.compression != "none":
                fmt1 = Writer1.CompressionFormat.LZ4 if self.compression == "lz4" else Writer1.CompressionFormat.BZ2
                self._bag.set_compression(fmt1)
            self._bag.open()
        else:
            from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            self._bag = Writer2(self.tmp, version=9, storage_plugin=StoragePlugin.MCAP)
            if self.compression != "none":
                self._bag.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            self._bag.open()

    @staticmethod
    def _remove(p: Path) -> None:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()

    # -- topics and messages -------------------------------------------------------------
    def add_topic(self, name: str, msgtype: str) -> None:
        """Declare a topic of ROS 2 type ``msgtype`` (e.g. 'sensor_msgs/msg/Imu')."""
        if name in self.topics:
            if self.topics[name] != msgtype:
                raise ValueError(f"topic {name} already added with type {self.topics[name]}")
            return
        self.topics[name] = msgtype
        self.counts[name] = 0
        if self._mcap is not None:
            msgdef, _ = TYPESTORE.generate_msgdef(msgtype, ros_version=2)
            self._conn[name] = self._mcap.add_channel(name, msgtype, msgdef)
        elif self.fmt == "ros1":
            self._conn[name] = self._bag.add_connection(name, msgtype, typestore=_TS1)
        else:
            self._conn[name] = self._bag.add_connection(name, msgtype, typestore=TYPESTORE)

    def serialize(self, topic: str, msg: object) -> bytes:
        """CDR bytes of a message object of the topic's type."""
        return bytes(TYPESTORE.serialize_cdr(msg, self.topics[topic]))

    def write(self, topic: str, t_ns: int, msg: object | bytes) -> None:
        """Write one message (object of the ROS 2 typestore, or CDR bytes) at log time ``t_ns``.

        ROS 1 bags get the ROS 1 serialisation of the object's ROS 1 twin (:func:`to_ros1`);
        CDR bytes are converted with rosbags' ``cdr_to_ros1`` (same-layout types only).
        """
        msgtype = self.topics[topic]
        self.counts[topic] += 1
        is_raw = isinstance(msg, bytes | bytearray | memoryview)
        if self.fmt == "ros1":
            raw1 = (
                TYPESTORE.cdr_to_ros1(msg, msgtype)  # type: ignore[arg-type]
                if is_raw
                else _TS1.serialize_ros1(to_ros1(msg), msgtype)
            )
            self._bag.write(self._conn[topic], int(t_ns), raw1)
            return
        cdr = msg if is_raw else TYPESTORE.serialize_cdr(msg, msgtype)
        if self._mcap is not None:
            self._mcap.add_message(self._conn[topic], int(t_ns), bytes(cdr))  # type: ignore[call-overload]
        else:
            self._bag.write(self._conn[topic], int(t_ns), cdr)

    def write_fixed_batch(
        self,
        topic: str,
        t_ns: NDArray[np.int64],
        stamp_ns: NDArray[np.int64],
        frame_id: str,
        values: NDArray[np.float64],
        child_frame_id: str | None = None,
    ) -> None:
        """Write n fixed-layout messages (see :func:`fixed_layout_payloads`) at log times ``t_ns``."""
        n = len(t_ns)
        if n == 0:
            return
        self.counts[topic] += n
        family: Literal["cdr", "ros1"] = "ros1" if self.fmt == "ros1" else "cdr"
        payloads = fixed_layout_payloads(family, stamp_ns, frame_id, values, child_frame_id)
        if self._mcap is not None:
            self._mcap.add_batch(self._conn[topic], np.asarray(t_ns, dtype=np.int64), payloads)
            return
        conn = self._conn[topic]
        write = self._bag.write
        raw = payloads.tobytes()
        k = payloads.shape[1]
        for i, t in enumerate(np.asarray(t_ns, dtype=np.int64).tolist()):
            write(conn, t, raw[i * k : (i + 1) * k])

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A named string map: an MCAP metadata record, ROS 2 custom_data; ROS 1 bags have no place for it."""
        if self._mcap is not None:
            self._mcap.add_metadata(name, data)
        elif self.fmt == "ros2":
            for k, v in data.items():
                self._bag.set_custom_data(f"{name}.{k}", v)

    def flush(self) -> None:
        """Hand buffered messages to the file (MCAP: write out the pending chunks)."""
        if self._mcap is not None:
            self._mcap.flush()

    # -- closing ------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the file and move it onto ``path`` (replacing an existing output)."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._mcap is not None:
                self._mcap.finish()
            else:
                self._bag.close()
        except BaseException:
            self._cleanup()
            raise
        if not defer(self.tmp, self.path, self._move_into_place):
            self._move_into_place()

    @property
    def written_path(self) -> Path:
        """Where the closed log is now: its temporary name until the command's transaction moves it."""
        return self.path if self._moved or not self.tmp.exists() else self.tmp

    def _move_into_place(self) -> None:
        self._moved = True
        if self.path.is_dir() and not self.path.is_symlink():
            old = self.path.parent / f".{self.path.name}.{os.getpid()}.old"
            self._remove(old)
            os.replace(self.path, old)
            os.replace(self.tmp, self.path)
            shutil.rmtree(old)
        else:
            if self.tmp.is_dir() and self.path.exists():
                self.path.unlink()
            os.replace(self.tmp, self.path)
        if self._tmp_parent is not None:
            self._remove(self._tmp_parent)

    def _cleanup(self) -> None:
        self._remove(self.tmp)
        if self._tmp_parent is not None:
            self._remove(self._tmp_parent)

    def abort(self) -> None:
        """Drop everything written so far."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._mcap is not None:
                self._mcap.abort()
            else:
                self._bag.abort()
        finally:
            self._cleanup()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
