"""One interface over ROS 1 bags, ROS 2 bags and MCAP files: topics, counts, time-ordered messages.

:func:`open_log` accepts

- a ROS 1 ``.bag`` (rosbags),
- a ROS 2 bag folder with ``metadata.yaml`` (rosbags); when the metadata does not match its
  storage (rosbags then yields no messages although the storage has them, e.g. a QoS
  mismatch) or there is no ``metadata.yaml`` (a bag to reindex), the storage files are read
  directly,
- a bare ``.db3`` or ``.mcap`` storage file (rosbags), and any other MCAP file (ros1
  encoded, non-ROS profile, schemaless channels, incomplete summaries) through the
  ``mcap`` library.

Messages stream in log-time order without loading the log; counts and times come from the
indexes where the format has them. Log (record) times are int64 nanoseconds; header
stamps are read by the pose / image readers, not here. Damaged input (empty, truncated,
unindexed, unreadable) raises :class:`~mavtool.errors.BadInput` naming file and problem.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import TracebackType

from mavtool.errors import BadInput
from mavtool.io.log_base import Backend, Message, TopicInfo
from mavtool.io.log_mcap import McapBackend, merge_messages
from mavtool.io.log_rosbags import RosbagsBackend, describe_error, rosbags_problem, storage_stats
from mavtool.io.mcap_records import MAGIC as MCAP_MAGIC
from mavtool.io.stamps import stamp_ns

__all__ = ["Log", "Message", "TopicInfo", "is_log_path", "open_log", "stamp_ns"]

ROS1_MAGIC = b"#ROSBAG V2.0"
SQLITE_MAGIC = b"SQLite format 3\x00"
STORAGE_SUFFIXES = (".db3", ".mcap")


class Log:
    """An open log (context manager). Use :func:`open_log`.

    Attributes:
        path: the path given to :func:`open_log`.
        kind: 'ros1', 'ros2' (rosbag2 folder or .db3 storage) or 'mcap' (a .mcap file).
        topics: topic name -> :class:`TopicInfo`, sorted by name.
        start_ns, end_ns: log times of the first and last message (int ns), None when empty.
    """

    def __init__(self, path: Path, kind: str, backends: list[Backend]) -> None:
        self.path = path
        self.kind = kind
        self._backends = backends
        merged: dict[str, TopicInfo] = {}
        for b in backends:
            for name, t in b.topic_infos().items():
                if name in merged:
                    m = merged[name]
                    firsts = [x for x in (m.first_ns, t.first_ns) if x is not None]
                    lasts = [x for x in (m.last_ns, t.last_ns) if x is not None]
                    t = TopicInfo(
                        name, m.msgtype or t.msgtype, m.count + t.count,
                        min(firsts) if firsts else None, max(lasts) if lasts else None, m.role or t.role,
                    )
                merged[name] = t
        self.topics: dict[str, TopicInfo] = dict(sorted(merged.items()))
        firsts = [t.first_ns for t in self.topics.values() if t.first_ns is not None and t.count]
        lasts = [t.last_ns for t in self.topics.values() if t.last_ns is not None and t.count]
        self.start_ns: int | None = min(firsts) if firsts else None
        self.end_ns: int | None = max(lasts) if lasts else None

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def messages(
        self, topics: Iterable[str] | None = None, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[Message]:
        """Messages of ``topics`` (all when None) in log-time order, streaming.

        ``start_ns`` and ``end_ns`` (log times, int ns) are inclusive bounds.

        Raises:
            BadInput: an unknown topic, or damage found while reading (including log times
                that go backwards in the stream, which only a damaged index gives).
        """
        wanted = None if topics is None else list(dict.fromkeys(topics))
        if wanted is not None:
            for t in wanted:
                if t not in self.topics:
                    have = ", ".join(self.topics) or "none"
                    raise BadInput(self.path, f"no such topic in the log (topics: {have})", t)
        return self._stream(wanted, start_ns, end_ns)

    def _stream(self, wanted: list[str] | None, start_ns: int | None, end_ns: int | None) -> Iterator[Message]:
        try:
            last: int | None = None
            for m in merge_messages([b.iter_messages(wanted, start_ns, end_ns) for b in self._backends]):
                if last is not None and m.log_time_ns < last:  # a damaged index (e.g. sqlite's) can say so
                    raise BadInput(self.path, f"damaged log: a message at log time {m.log_time_ns} ns comes after "
                                              f"one at {last} ns (its time order is broken)", m.topic)
                last = m.log_time_ns
                yield m
        except BadInput:
            raise
        except MemoryError as exc:
            raise BadInput(self.path, "damaged log, reading failed: a length in it asks for more memory "
                                      "than there is") from exc
        except Exception as exc:
            raise BadInput(self.path, f"damaged log, reading failed: {describe_error(exc)}") from exc

    @property
    def fork_safe(self) -> bool:
        """Whether a forked process may go on reading this open log (the parent no longer
        reading it): true for files read with plain reads (ROS 1 bags, MCAP), false for rosbag2
        sqlite3 storage, whose SQLite connection must not cross a fork (told by each storage
        file's header, whatever its name)."""
        return not any(
            _sqlite_file(f) for b in self._backends if isinstance(b, RosbagsBackend) for f in b.storage_paths()
        )

    def topics_by_role(self, role: str) -> list[str]:
        """Names of the topics with ``role`` (see :mod:`mavtool.io.roles`), sorted."""
        return [name for name, t in self.topics.items() if t.role == role]

    def metadata(self) -> dict[str, dict[str, str]]:
        """MCAP metadata records by name ({} where there are none or the log is not MCAP)."""
        out: dict[str, dict[str, str]] = {}
        for b in self._backends:
            out.update(b.metadata())
        return out

    def close(self) -> None:
        for b in self._backends:
            b.close()
        self._backends = []

    def __enter__(self) -> Log:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _sqlite_file(path: Path) -> bool:
    """Whether ``path`` starts like an SQLite database (unreadable: assumed so)."""
    try:
        with path.open("rb") as f:
            return f.read(len(SQLITE_MAGIC)) == SQLITE_MAGIC
    except OSError:
        return True


def _sniff(path: Path) -> str:
    with path.open("rb") as f:
        head = f.read(16)
    if head.startswith(ROS1_MAGIC):
        return ".bag"
    if head.startswith(MCAP_MAGIC):
        return ".mcap"
    if head.startswith(SQLITE_MAGIC):
        return ".db3"
    raise BadInput(path, "not a ROS 1 bag, ROS 2 bag or MCAP file (unknown format)")


def is_log_path(path: str | Path) -> bool:
    """Whether ``path`` is an existing log file (.bag/.db3/.mcap) or a ROS 2 bag folder."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file() or any(p.glob("*.db3")) or any(p.glob("*.mcap"))
    return p.is_file() and p.suffix in (".bag", *STORAGE_SUFFIXES)


def _rosbags(display: Path, paths: list[Path], kind: str) -> RosbagsBackend:
    try:
        return RosbagsBackend(display, paths, kind)
    except BadInput:
        raise
    except Exception as exc:
        raise BadInput(display, rosbags_problem(exc)) from exc


def _with_stats(backend: RosbagsBackend, paths: list[Path]) -> None:
    try:
        backend.set_stats(storage_stats(paths))
    except BadInput:
        raise
    except Exception:
        backend.set_stats(None)


def _open_ros2_folder(p: Path) -> Log:
    storage = sorted(x for x in p.iterdir() if x.is_file() and x.suffix in STORAGE_SUFFIXES)
    has_metadata = (p / "metadata.yaml").is_file()
    if not has_metadata and not storage:
        raise BadInput(p, "not a ROS 2 bag folder (no metadata.yaml and no .db3/.mcap storage files)")
    mcap_only = bool(storage) and all(f.suffix == ".mcap" for f in storage)
    mcap_backends = [McapBackend(f) for f in storage] if mcap_only else []
    if mcap_backends and not all(b.indexed for b in mcap_backends):
        # rosbags cannot stream unindexed MCAP storage in time order: read each file with the mcap library
        return Log(p, "ros2", list(mcap_backends))
    try:
        # without metadata.yaml (a bag to reindex) the storage files are read directly
        b = _rosbags(p, [p] if has_metadata else storage, "ros2")
    except BadInput as exc:
        if mcap_backends and "parse" in exc.problem.lower():
            # rosbags cannot parse a message definition (e.g. service events): the mcap library can
            return Log(p, "ros2", list(mcap_backends))
        raise
    for mb in mcap_backends:
        mb.close()
    files = b.storage_paths() if has_metadata else storage
    try:
        stats = storage_stats(files) if files else None
    except Exception:
        stats = None
    if has_metadata and stats is not None:
        listed = {c.topic for c in b.connections}
        stored = [name for name, (n, _f, _l) in stats.items() if n > 0]
        mismatch = any(name not in listed or not b.yields_topic(name) for name in stored)
        if mismatch and all(f.parent == p for f in files):
            # metadata.yaml does not match its storage (QoS / type mismatch): read the storage itself
            b.close()
            b = _rosbags(p, files, "ros2")
    b.set_stats(stats)
    return Log(p, "ros2", [b])


def _check_ros1_magic(path: Path) -> None:
    """BadInput unless ``path`` starts with the ROS 1 bag version line (rosbags would try to decode any bytes)."""
    with path.open("rb") as f:
        head = f.read(len(ROS1_MAGIC) + 1)
    if head != ROS1_MAGIC + b"\n":
        if head.startswith(b"#ROSBAG V"):
            version = head[len("#ROSBAG V"):].split(b"\n")[0].decode("ascii", "replace")
            raise BadInput(path, f"ROS 1 bag of version {version!r}: only version 2.0 is supported")
        raise BadInput(path, f"not a ROS 1 bag (bad header: it starts with {head[:13]!r}, not '#ROSBAG V2.0')")


def _ros1_fields(header: bytes) -> dict[bytes, bytes]:
    """The ``name=value`` fields of a ROS 1 record header (malformed entries end the parse)."""
    fields: dict[bytes, bytes] = {}
    pos = 0
    while pos + 4 <= len(header):
        (n,) = struct.unpack_from("<I", header, pos)
        name, sep, value = header[pos + 4 : pos + 4 + n].partition(b"=")
        if not sep or pos + 4 + n > len(header):
            break
        fields[name] = value
        pos += 4 + n
    return fields


def _u(value: bytes | None) -> int | None:
    return int.from_bytes(value, "little") if value is not None and len(value) in (4, 8) else None


def check_ros1_records(path: Path) -> None:
    """BadInput when the records of an indexed ROS 1 bag do not hold together.

    Walks the top-level records (header and data lengths; chunks skipped), reading their
    headers only, and checks that every length stays inside the file, that the index
    position and the chunk positions of the chunk-info records are record starts (of a chunk)
    and that a chunk-info record holds its count of entries. rosbags reads the records at
    those positions and the lengths they give, so a truncated bag or a lying length or
    position is refused here before rosbags allocates what it asks for. A bag whose header
    says it is not indexed is left to rosbags (which says so).
    """
    size = path.stat().st_size
    pos = len(ROS1_MAGIC) + 1
    ops: dict[int, bytes] = {}
    chunk_infos: list[tuple[int, int | None]] = []
    index_pos: int | None = None
    with path.open("rb") as f:
        while pos < size:
            f.seek(pos)
            head = f.read(4)
            if len(head) < 4:
                raise BadInput(path, f"truncated or damaged ROS 1 bag: it ends inside the record at byte {pos}")
            (hlen,) = struct.unpack("<I", head)
            left = size - pos - 8
            if hlen > left:
                raise BadInput(path, f"truncated or damaged ROS 1 bag: the record at byte {pos} claims a {hlen}-byte "
                                     f"header, {max(left, 0)} bytes are left")
            fields = _ros1_fields(f.read(hlen))
            (dlen,) = struct.unpack("<I", f.read(4))
            if dlen > left - hlen:
                raise BadInput(path, f"truncated or damaged ROS 1 bag: the record at byte {pos} claims {dlen} bytes "
                                     f"of data, {left - hlen} are left")
            op = fields.get(b"op", b"")[:1]
            if index_pos is None:  # the bag header comes first
                index_pos = _u(fields.get(b"index_pos"))
                if index_pos == 0:
                    return  # not indexed: rosbags says so
            elif op == b"\x06":
                count = _u(fields.get(b"count"))
                if count is not None and dlen != 8 * count:
                    raise BadInput(path, f"truncated or damaged ROS 1 bag: the chunk info at byte {pos} claims "
                                         f"{count} entries in {dlen} bytes")
                chunk_infos.append((pos, _u(fields.get(b"chunk_pos"))))
            ops[pos] = op
            pos += 8 + hlen + dlen
    if index_pos is not None and index_pos != size and index_pos not in ops:
        raise BadInput(path, f"truncated or damaged ROS 1 bag: its index position {index_pos} is not a record start")
    for at, chunk_pos in chunk_infos:
        if chunk_pos is not None and ops.get(chunk_pos) != b"\x05":
            raise BadInput(path, f"truncated or damaged ROS 1 bag: the chunk info at byte {at} points at byte "
                                 f"{chunk_pos}, which is not a chunk")


def open_log(path: str | Path) -> Log:
    """Open a ROS 1 bag, a ROS 2 bag (folder or bare .db3/.mcap) or an MCAP file.

    Raises:
        BadInput: missing, empty, truncated, unindexed or otherwise unreadable logs; any
            error of the underlying readers (rosbags, mcap, sqlite, the decompressors) on a
            damaged log comes out as BadInput, its cause chained.
    """
    p = Path(path)
    if not p.exists():
        raise BadInput(p, "no such file or folder")
    try:
        return _open(p)
    except BadInput:
        raise
    except MemoryError as exc:
        raise BadInput(p, "damaged log: a length in it asks for more memory than there is") from exc
    except RecursionError as exc:
        raise BadInput(p, "damaged log: nested too deeply to read") from exc
    except OSError as exc:
        raise BadInput(p, f"cannot read the log ({exc.strerror or describe_error(exc)})") from exc
    except Exception as exc:
        raise BadInput(p, f"damaged log, cannot be opened: {describe_error(exc)}") from exc


def _open(p: Path) -> Log:
    if p.is_dir():
        return _open_ros2_folder(p)
    if p.stat().st_size == 0:
        raise BadInput(p, "empty file (0 bytes)")
    suffix = p.suffix if p.suffix in (".bag", *STORAGE_SUFFIXES) else _sniff(p)
    if suffix == ".bag":
        _check_ros1_magic(p)
        check_ros1_records(p)
        return Log(p, "ros1", [_rosbags(p, [p], "ros1")])
    if suffix == ".db3":
        with p.open("rb") as f:
            if f.read(len(SQLITE_MAGIC)) != SQLITE_MAGIC:
                raise BadInput(p, "not a ROS 2 sqlite3 storage file (no SQLite header)")
        b = _rosbags(p, [p], "ros2")
        _with_stats(b, [p])
        return Log(p, "ros2", [b])
    # MCAP: rosbags reads indexed ros2-profile files; everything else goes through the mcap library
    mb = McapBackend(p)
    if mb.indexed and mb.profile == "ros2":
        try:
            rb = RosbagsBackend(p, [p], "ros2")
        except Exception:
            return Log(p, "mcap", [mb])
        rb.set_stats(mb.topic_stats())
        mb.close()
        return Log(p, "mcap", [rb])
    return Log(p, "mcap", [mb])
