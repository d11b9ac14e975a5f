"""MCAP records (specification: https://mcap.dev/spec), written with numpy in bulk.

:class:`McapFile` writes a plain MCAP file (profile ``ros2``, ``ros2msg`` schemas, CDR
channels), chunked (zstd, lz4 or none), with message indexes, chunk indexes, statistics,
metadata records and summary offsets. A batch of fixed-size messages (millions of IMU
samples) becomes message records in one numpy copy; pending messages are sorted by log time
(int64 ns) before they are cut into chunks of about ``chunk_size`` bytes.
"""

from __future__ import annotations

import itertools
import struct
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from mavtool import __version__

Compression = Literal["zstd", "lz4", "none"]

MAGIC = b"\x89MCAP0\r\n"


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


def sorted_records(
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


class McapFile:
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
            flat = sorted_records(pieces, order, lengths)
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
