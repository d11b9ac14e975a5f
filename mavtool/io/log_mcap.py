"""MCAP files through the ``mcap`` library: any profile, ros1/ros2 encodings, schemaless channels.

Indexed files (a summary with chunk indexes, message indexes and every channel) are read
through the index: counts and per-topic first/last log times come from the message-index
records without decompressing chunks, messages stream chunk by chunk in log-time order.
Other files (no summary, no message index, or a summary missing channels or schemas) are
scanned once at open for counts and times; their messages stream in file order, and are
sorted in memory only when that scan found log times out of order.
"""

from __future__ import annotations

import heapq
import inspect
import struct
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.errors import BadInput
from mavtool.io.log_base import Decoder, Message, TopicInfo
from mavtool.io.log_decode import cached_typestore, make_decoder
from mavtool.io.mcap_checks import (
    MAX_LOG_TIME_NS,
    OP_CHUNK,
    BoundedFile,
    check_chunk,
    check_mcap_file,
    check_records,
    check_summary,
    open_bounded,
)
from mavtool.io.mcap_records import MAGIC
from mavtool.io.roles import normalize_msgtype, span_rate_hz, topic_role

_OP_MESSAGE_INDEX = 0x07


@dataclass
class _ChannelStats:
    count: int = 0
    first: int | None = None
    last: int | None = None

    def add(self, count: int, first: int, last: int) -> None:
        self.count += count
        self.first = first if self.first is None else min(self.first, first)
        self.last = last if self.last is None else max(self.last, last)


def _parse_message_indexes(data: bytes, stats: dict[int, _ChannelStats]) -> None:
    """Add the MessageIndex records in ``data`` (one chunk's index block) to ``stats``."""
    pos, n = 0, len(data)
    while pos + 9 <= n:
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        body = pos + 9
        if op == _OP_MESSAGE_INDEX:
            cid, rec_len = struct.unpack_from("<HI", data, body)
            if rec_len % 16 or body + 6 + rec_len > min(n, body + length):
                raise ValueError(f"message index record of channel {cid} claims {rec_len} bytes of entries")
            entries = np.frombuffer(data, dtype="<u8", count=rec_len // 8, offset=body + 6).reshape(-1, 2)
            s = stats.setdefault(cid, _ChannelStats())
            if len(entries):
                times = entries[:, 0]
                if int(times.max()) > MAX_LOG_TIME_NS:
                    raise ValueError(f"message index of channel {cid} has a log time beyond int64 nanoseconds")
                s.add(len(entries), int(times.min()), int(times.max()))
        pos = body + length


class McapBackend:
    """One MCAP file (any profile) read with the ``mcap`` library."""

    kind = "mcap"

    def __init__(self, path: Path) -> None:
        from mcap.reader import SeekingReader

        self.path = path
        check_mcap_file(path)
        self._schemas: dict[int, Any] = {}
        self._channels: dict[int, Any] = {}
        self._stats: dict[int, _ChannelStats] = {}
        self._metadata: dict[str, dict[str, str]] = {}
        self._sorted = True
        self._decoders: dict[int, Decoder] = {}
        self._stores: dict[int, Any] = {}
        self._size = path.stat().st_size
        try:
            raw, f = open_bounded(path)
            with raw:
                reader = SeekingReader(f, record_size_limit=self._size)  # type: ignore[arg-type]
                self.profile = reader.get_header().profile
                summary = reader.get_summary()
                self.indexed = self._read_index(f, summary)
                if self.indexed:
                    try:
                        self._metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
                    except Exception:
                        self._metadata = {}
        except BadInput:
            raise
        except Exception as exc:
            raise BadInput(path, f"corrupt MCAP file: {_describe(exc)}") from exc
        if not self.indexed:
            self._scan()
        self._kind_default = "ros1" if self.profile == "ros1" else "ros2"

    # ------------------------------------------------------------------ opening
    def _read_index(self, f: BoundedFile, summary: Any) -> bool:
        """Use the summary when it is complete; False means a linear scan is needed.

        Every chunk the index names is checked (:func:`check_chunk`) before anything reads it."""
        if summary is None or not summary.chunk_indexes:
            return False
        check_summary(self.path, f, self._size)
        stats: dict[int, _ChannelStats] = {}
        for ci in summary.chunk_indexes:
            if ci.message_index_length == 0 or not ci.message_index_offsets:
                return False
            if ci.chunk_start_offset + ci.chunk_length + ci.message_index_length > self._size - len(MAGIC):
                return False
            f.seek(ci.chunk_start_offset)
            if f.read(1) != bytes([OP_CHUNK]):
                return False
            found = check_chunk(self.path, f, ci.chunk_start_offset, self._size)
            if (ci.uncompressed_size, ci.compressed_size, ci.compression) != found:
                return False  # the index disagrees with its chunk (other readers trust the index)
            f.seek(ci.chunk_start_offset + ci.chunk_length)
            block = f.read(ci.message_index_length)
            if len(block) != ci.message_index_length:
                return False
            _parse_message_indexes(block, stats)
        for cid in stats:
            ch = summary.channels.get(cid)
            if ch is None or (ch.schema_id != 0 and ch.schema_id not in summary.schemas):
                return False
        st = summary.statistics
        if st is not None and {k: v for k, v in st.channel_message_counts.items() if v} != {
            k: s.count for k, s in stats.items() if s.count
        }:
            return False
        self._schemas = dict(summary.schemas)
        self._channels = dict(summary.channels)
        self._stats = stats
        return True

    def _scan(self) -> None:
        from mcap.records import Channel, Metadata, Schema
        from mcap.records import Message as McapMessage
        from mcap.stream_reader import StreamReader

        last = None
        try:
            raw, f = open_bounded(self.path)
            with raw:
                check_records(self.path, f, self._size)
                f.seek(0)
                for rec in StreamReader(f, record_size_limit=self._size).records:  # type: ignore[arg-type]
                    if isinstance(rec, McapMessage):
                        if rec.channel_id not in self._channels:
                            raise BadInput(self.path, f"message on unknown channel id {rec.channel_id}")
                        if rec.log_time > MAX_LOG_TIME_NS:
                            raise BadInput(self.path, f"message log time {rec.log_time} beyond int64 nanoseconds")
                        s = self._stats.setdefault(rec.channel_id, _ChannelStats())
                        s.add(1, rec.log_time, rec.log_time)
                        if last is not None and rec.log_time < last:
                            self._sorted = False
                        last = rec.log_time
                    elif isinstance(rec, Channel):
                        self._channels[rec.id] = rec
                    elif isinstance(rec, Schema):
                        self._schemas[rec.id] = rec
                    elif isinstance(rec, Metadata):
                        self._metadata[rec.name] = dict(rec.metadata)
        except BadInput:
            raise
        except Exception as exc:
            raise BadInput(self.path, f"corrupt MCAP file: {_describe(exc)}") from exc

    # ------------------------------------------------------------------ queries
    def _msgtype(self, cid: int) -> str:
        ch = self._channels[cid]
        schema = self._schemas.get(ch.schema_id) if ch.schema_id else None
        return normalize_msgtype(schema.name) if schema is not None else ""

    def topic_infos(self) -> dict[str, TopicInfo]:
        by_topic: dict[str, tuple[str, _ChannelStats]] = {}
        for cid, ch in self._channels.items():
            s = self._stats.get(cid, _ChannelStats())
            msgtype, agg = by_topic.get(ch.topic, (self._msgtype(cid), _ChannelStats()))
            if s.count and s.first is not None and s.last is not None:
                agg.add(s.count, s.first, s.last)
            by_topic[ch.topic] = (msgtype, agg)
        return {
            name: TopicInfo(name, t, s.count, s.first, s.last, topic_role(name, t, span_rate_hz(s.count, s.first, s.last)))
            for name, (t, s) in sorted(by_topic.items())
        }

    def metadata(self) -> dict[str, dict[str, str]]:
        return dict(self._metadata)

    def topic_stats(self) -> dict[str, tuple[int, int | None, int | None]]:
        """Per-topic (count, first log time, last log time)."""
        return {name: (t.count, t.first_ns, t.last_ns) for name, t in self.topic_infos().items()}

    def _decoder(self, cid: int) -> Decoder:
        dec = self._decoders.get(cid)
        if dec is not None:
            return dec
        ch = self._channels[cid]
        schema = self._schemas.get(ch.schema_id) if ch.schema_id else None
        store = None
        msgtype = ""
        if schema is not None:
            msgtype = schema.name
            if schema.data:
                if schema.id not in self._stores:
                    try:
                        self._stores[schema.id] = cached_typestore(
                            schema.encoding, schema.name, bytes(schema.data).decode()
                        )
                    except Exception as exc:
                        self._stores[schema.id] = exc
                got = self._stores[schema.id]
                if isinstance(got, Exception) and ch.message_encoding in ("cdr", "ros1"):
                    problem = f"cannot parse the message definition of {schema.name!r}: {_describe(got)}"
                    dec = _failing_decoder(self.path, ch.topic, problem)
                    self._decoders[cid] = dec
                    return dec
                store = None if isinstance(got, Exception) else got
        dec = make_decoder(str(self.path), ch.topic, msgtype, ch.message_encoding, store, self._kind_default)
        self._decoders[cid] = dec
        return dec

    def iter_messages(
        self, topics: Collection[str] | None, start_ns: int | None, end_ns: int | None
    ) -> Iterator[Message]:
        """Messages in log-time order, ``start_ns`` / ``end_ns`` inclusive (int ns)."""
        wanted = None if topics is None else set(topics)
        if wanted is not None and not wanted:
            return
        if self.indexed:
            yield from self._iter_indexed(wanted, start_ns, end_ns)
        elif self._sorted:
            yield from self._iter_scan(wanted, start_ns, end_ns)
        else:
            # unindexed and out of order: the only way to time order is to hold the messages
            buffered = list(self._iter_scan(wanted, start_ns, end_ns))
            buffered.sort(key=lambda m: m.log_time_ns)
            yield from buffered

    def _iter_indexed(self, wanted: set[str] | None, start_ns: int | None, end_ns: int | None) -> Iterator[Message]:
        from mcap.reader import SeekingReader

        raw, f = open_bounded(self.path)
        with raw:
            reader = SeekingReader(f, record_size_limit=self._size)  # type: ignore[arg-type]
            topics = None if wanted is None else sorted(wanted)
            stop = None if end_ns is None else end_ns + 1
            if "starting_at" in inspect.signature(reader.iter_messages).parameters:
                it = reader.iter_messages(topics, log_time_order=True, starting_at=start_ns, ending_before=stop)
            else:  # mcap < 1.3
                it = reader.iter_messages(topics, start_time=start_ns, end_time=stop, log_time_order=True)
            types = {cid: self._msgtype(cid) for cid in self._channels}
            for _schema, ch, msg in it:
                if msg.log_time > MAX_LOG_TIME_NS:
                    raise BadInput(self.path, f"message log time {msg.log_time} beyond int64 nanoseconds", ch.topic)
                yield Message(ch.topic, types[ch.id], msg.log_time, msg.data, self._decoder(ch.id))

    def _iter_scan(self, wanted: set[str] | None, start_ns: int | None, end_ns: int | None) -> Iterator[Message]:
        from mcap.records import Message as McapMessage
        from mcap.stream_reader import StreamReader

        types = {cid: self._msgtype(cid) for cid in self._channels}
        topic_of = {cid: ch.topic for cid, ch in self._channels.items()}
        raw, f = open_bounded(self.path)
        with raw:
            for rec in StreamReader(f, record_size_limit=self._size).records:  # type: ignore[arg-type]
                if not isinstance(rec, McapMessage):
                    continue
                topic = topic_of[rec.channel_id]
                if wanted is not None and topic not in wanted:
                    continue
                t = rec.log_time
                if (start_ns is not None and t < start_ns) or (end_ns is not None and t > end_ns):
                    continue
                yield Message(topic, types[rec.channel_id], t, rec.data, self._decoder(rec.channel_id))

    def close(self) -> None:
        self._decoders.clear()


def _failing_decoder(path: Path, topic: str, problem: str) -> Decoder:
    def fail(raw: bytes) -> Any:
        raise BadInput(path, problem, topic)

    return fail


def _describe(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) < 200 else text[:197] + "..."


def mcap_topic_stats(path: Path) -> dict[str, tuple[int, int | None, int | None]]:
    """Per-topic (count, first log time, last log time) of one MCAP file, from its index when it has one."""
    return McapBackend(path).topic_stats()


def merge_messages(iterators: list[Iterator[Message]]) -> Iterator[Message]:
    """Merge time-ordered message streams of several files into one, by log time."""
    if len(iterators) == 1:
        return iterators[0]
    return heapq.merge(*iterators, key=lambda m: m.log_time_ns)
