"""ROS 1 bags and rosbag2 recordings (folders or bare .db3/.mcap storage files) through rosbags' AnyReader.

Counts and per-topic first/last record times come from the indexes: the ROS 1 bag index,
an SQL aggregate over the rosbag2 sqlite3 storage (opened read-only and immutable, so the
input and its -shm/-wal files are never touched), or the MCAP message indexes.
"""

from __future__ import annotations

import heapq
import re
import sqlite3
import struct
from collections import OrderedDict
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import Any
from urllib.parse import quote

from mavtool.errors import BadInput
from mavtool.io.log_base import Decoder, Message, TopicInfo
from mavtool.io.log_decode import connection_typestore, default_typestore, make_decoder
from mavtool.io.log_mcap import McapBackend, mcap_topic_stats
from mavtool.io.mcap_checks import MAX_LOG_TIME_NS
from mavtool.io.roles import normalize_msgtype, span_rate_hz, topic_role

Stats = dict[str, tuple[int, int | None, int | None]]

#: decompressed ROS 1 chunks kept while streaming (bags whose chunks overlap in time)
ROS1_CHUNK_CACHE = 8
_OP_MSGDATA = 0x02
_OP_CONNECTION = 0x07


def _record_header(buf: bytes, pos: int, length: int) -> dict[bytes, bytes]:
    """Fields of a ROS 1 record header (``len name=value`` entries) in ``buf[pos:pos+length]``."""
    fields = {}
    end = pos + length
    while pos < end:
        (n,) = struct.unpack_from("<I", buf, pos)
        name, _, value = bytes(buf[pos + 4 : pos + 4 + n]).partition(b"=")
        fields[name] = value
        pos += 4 + n
    return fields


_LZ4_MAGIC = b"\x04\x22\x4d\x18"


def _check_lz4_frame(raw: bytes, chunk_pos: int) -> None:
    """ValueError when an lz4 chunk's frame declares more bytes than its data can hold (the
    decompressor would allocate them first); see :data:`mavtool.io.mcap_checks.MAX_RATIO`."""
    if not raw.startswith(_LZ4_MAGIC):
        return
    import lz4.frame

    from mavtool.io.mcap_checks import MAX_RATIO, RATIO_SLACK

    content = int(lz4.frame.get_frame_info(raw[:32]).get("content_size", 0))
    if content > MAX_RATIO["lz4"] * len(raw) + RATIO_SLACK:
        raise ValueError(f"the lz4 chunk at byte {chunk_pos} claims {content} bytes from {len(raw)}")


def ros1_messages(reader: Any, conns: list[Any], start: int | None, stop: int | None) -> Iterator[tuple[Any, int, bytes]]:
    """(connection, record time ns, payload) of one rosbags ROS 1 reader, in its index order.

    The same order as ``reader.messages`` (the per-connection indexes merged by time), but
    keeping the last few decompressed chunks: rosbags re-reads a chunk at every switch,
    which costs a decompression per message when chunks overlap in time.
    """
    bio, chunks = reader.bio, reader.chunks
    connmap = {c.id: c for c in reader.connections}
    cache: OrderedDict[int, bytes] = OrderedDict()
    for entry in heapq.merge(*[reader.indexes[c.id] for c in conns]):
        if start is not None and entry.time < start:
            continue
        if stop is not None and entry.time >= stop:
            return
        buf = cache.get(entry.chunk_pos)
        if buf is None:
            chunk = chunks[entry.chunk_pos]
            bio.seek(chunk.datapos)
            raw = bio.read(chunk.datasize)
            if len(raw) != chunk.datasize:
                raise ValueError(f"chunk at byte {entry.chunk_pos} is truncated")
            _check_lz4_frame(raw, entry.chunk_pos)
            buf = chunk.decompressor(raw)
            cache[entry.chunk_pos] = buf
            if len(cache) > ROS1_CHUNK_CACHE:
                cache.popitem(last=False)
        else:
            cache.move_to_end(entry.chunk_pos)
        pos = entry.offset
        while True:
            (hlen,) = struct.unpack_from("<I", buf, pos)
            fields = _record_header(buf, pos + 4, hlen)
            pos += 4 + hlen
            (dlen,) = struct.unpack_from("<I", buf, pos)
            pos += 4
            op = fields.get(b"op", b"\x00")[0]
            if op != _OP_CONNECTION:
                break
            pos += dlen
        if op != _OP_MSGDATA:
            raise ValueError(f"expected message data in chunk at byte {entry.chunk_pos}, offset {entry.offset}")
        (cid,) = struct.unpack("<I", fields[b"conn"])
        yield connmap[cid], entry.time, bytes(buf[pos : pos + dlen])


def sqlite_topic_stats(path: Path) -> Stats:
    """Per-topic (count, first, last) record times of a rosbag2 sqlite3 storage file, read-only."""
    uri = f"file:{quote(str(path.resolve()))}?mode=ro&immutable=1"
    con = sqlite3.connect(uri, uri=True)
    try:
        names = dict(con.execute("SELECT id, name FROM topics").fetchall())
        rows = con.execute(
            "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id"
        ).fetchall()
    finally:
        con.close()
    out: Stats = {name: (0, None, None) for name in names.values()}
    for tid, n, first, last in rows:
        if tid in names:
            out[names[tid]] = (int(n), int(first), int(last))
    return out


def storage_stats(paths: list[Path]) -> Stats | None:
    """Per-topic stats summed over rosbag2 storage files; None when a file is of another kind."""
    total: Stats = {}
    for p in paths:
        if p.suffix == ".db3":
            part = sqlite_topic_stats(p)
        elif p.suffix == ".mcap":
            part = mcap_topic_stats(p)
        else:
            return None
        for name, (n, first, last) in part.items():
            n0, f0, l0 = total.get(name, (0, None, None))
            firsts = [x for x in (f0, first) if x is not None]
            lasts = [x for x in (l0, last) if x is not None]
            total[name] = (n0 + n, min(firsts) if firsts else None, max(lasts) if lasts else None)
    return total


def rosbags_problem(exc: BaseException) -> str:
    """One line describing a rosbags error, with mavtool's wording for the common damage."""
    text = " ".join(str(exc).split())
    low = text.lower()
    if "seems to be empty" in low:
        return "empty file (no data)"
    if "not indexed" in low:
        return "ROS 1 bag is not indexed (run `rosbag reindex` on a copy)"
    if "index looks damaged" in low or "could not be read" in low:
        inner = re.sub(r"^.*?damaged:\s*|[()',]+$|^\('", "", text).strip(" ('\",)")
        return f"truncated or damaged ROS 1 bag: its index cannot be read ({inner})"
    if "end magic" in low:
        return "truncated MCAP file (no footer / end magic: the file ends early)"
    if "serialization format" in low:
        return f"unsupported serialization format in metadata.yaml ({text})"
    return describe_error(exc)


#: exceptions whose message says what is wrong on its own (the others get their type name)
_SELF_EXPLAINING = ("ReaderError", "AnyReaderError", "Rosbag2Error", "McapError", "DeserializationError", "BadInput")


def describe_error(exc: BaseException) -> str:
    """One line (at most 200 characters) naming what a reader library complained about."""
    text = " ".join(str(exc).split())
    name = type(exc).__name__
    if name == "EndOfFile":  # mcap's, without a message
        return "truncated: the file ends inside a record"
    if len(text) > 200:
        text = text[:197] + "..."
    if not text:
        return name
    if any(n in (c.__name__ for c in type(exc).__mro__) for n in _SELF_EXPLAINING):
        return text
    return f"{name}: {text}"


class RosbagsBackend:
    """Log read by rosbags' AnyReader: several ROS 1 bags, or one rosbag2 folder / storage files."""

    def __init__(self, display_path: Path, paths: list[Path], kind: str, stats: Stats | None = None) -> None:
        from rosbags.highlevel import AnyReader

        self.path = display_path
        self.kind = kind
        self._reader = AnyReader(paths, default_typestore=default_typestore(kind))
        self._reader.open()
        self._stats = stats
        self._decoders: dict[tuple[str, str], Decoder] = {}

    @property
    def connections(self) -> list[Any]:
        return list(self._reader.connections)

    def storage_paths(self) -> list[Path]:
        """The storage files behind a rosbag2 reader (empty for ROS 1)."""
        out: list[Path] = []
        for r in self._reader.readers:
            storage = getattr(r, "storage", None)
            subs = getattr(storage, "storages", None)
            for s in subs if subs is not None else [storage]:
                p = getattr(s, "path", None)
                if p is not None:
                    out.append(Path(p))
        return out

    def set_stats(self, stats: Stats | None) -> None:
        self._stats = stats

    def yields_topic(self, topic: str) -> bool:
        """Whether the reader yields at least one message on ``topic`` (probes the first one)."""
        conns = [c for c in self._reader.connections if c.topic == topic]
        return bool(conns) and next(iter(self._reader.messages(connections=conns)), None) is not None

    def topic_infos(self) -> dict[str, TopicInfo]:
        groups: dict[str, list[Any]] = {}
        for c in self._reader.connections:
            groups.setdefault(c.topic, []).append(c)
        out: dict[str, TopicInfo] = {}
        for name in sorted(groups):
            conns = groups[name]
            msgtype = normalize_msgtype(conns[0].msgtype)
            count = sum(c.msgcount for c in conns)
            first = last = None
            if self.kind == "ros1":
                times = [ix for c in conns if (ix := c.owner.indexes.get(c.id))]
                if times:
                    first = min(ix[0].time for ix in times)
                    last = max(ix[-1].time for ix in times)
            elif self._stats is not None and name in self._stats:
                count, first, last = self._stats[name]
            out[name] = TopicInfo(name, msgtype, count, first, last, topic_role(name, msgtype, span_rate_hz(count, first, last)))
        return out

    def _decoder(self, topic: str, msgtype: str) -> Decoder:
        key = (topic, msgtype)
        dec = self._decoders.get(key)
        if dec is None:
            enc = "ros1" if self.kind == "ros1" else "cdr"
            # the definition the connection carries, parsed once per process (see cached_typestore);
            # else the reader's typestore (all the log's definitions)
            conns = [c for c in self._reader.connections if c.topic == topic and c.msgtype == msgtype]
            store = connection_typestore(conns[0]) if conns else None
            if store is None or msgtype not in store.fielddefs:
                store = self._reader.typestore
            dec = make_decoder(str(self.path), topic, msgtype, enc, store, self.kind)
            self._decoders[key] = dec
        return dec

    def iter_messages(
        self, topics: Collection[str] | None, start_ns: int | None, end_ns: int | None
    ) -> Iterator[Message]:
        """Messages in record-time order, ``start_ns`` / ``end_ns`` inclusive (int ns)."""
        conns = list(self._reader.connections)
        if topics is not None:
            wanted = set(topics)
            conns = [c for c in conns if c.topic in wanted]
            if not conns:
                return
        types = {id(c): normalize_msgtype(c.msgtype) for c in conns}
        decoders = {id(c): self._decoder(c.topic, c.msgtype) for c in conns}
        stop = None if end_ns is None else end_ns + 1
        for c, t, raw in self._raw_messages(conns, start_ns, stop):
            if not -MAX_LOG_TIME_NS <= t <= MAX_LOG_TIME_NS:
                raise BadInput(self.path, f"message log time {t} beyond int64 nanoseconds", c.topic)
            yield Message(c.topic, types[id(c)], t, raw, decoders[id(c)])

    def _raw_messages(self, conns: list[Any], start: int | None, stop: int | None) -> Iterator[tuple[Any, int, bytes]]:
        readers = self._reader.readers
        if self.kind == "ros1" and all(hasattr(r, a) for r in readers for a in ("bio", "chunks", "indexes")):
            by_reader = [(r, [c for c in conns if c.owner is r]) for r in readers]
            streams = [ros1_messages(r, cs, start, stop) for r, cs in by_reader if cs]
            return heapq.merge(*streams, key=lambda x: x[1]) if len(streams) > 1 else iter(streams[0]) if streams else iter(())
        return self._reader.messages(connections=conns, start=start, stop=stop)

    def metadata(self) -> dict[str, dict[str, str]]:
        """MCAP metadata records of the MCAP storage files ({} for ROS 1 and sqlite3)."""
        out: dict[str, dict[str, str]] = {}
        for p in self.storage_paths():
            if p.suffix == ".mcap" and p.is_file():
                try:
                    out.update(McapBackend(p).metadata())
                except BadInput:
                    continue
        return out

    def close(self) -> None:
        self._reader.close()
