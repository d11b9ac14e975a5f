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

from collections.abc import Iterable, Iterator
from pathlib import Path
from types import TracebackType

from mavtool.errors import BadInput
from mavtool.io.log_base import Backend, Message, TopicInfo
from mavtool.io.log_mcap import McapBackend, merge_messages
from mavtool.io.log_rosbags import RosbagsBackend, rosbags_problem, storage_stats
from mavtool.io.stamps import stamp_ns

__all__ = ["Log", "Message", "TopicInfo", "is_log_path", "open_log", "stamp_ns"]

ROS1_MAGIC = b"#ROSBAG V2.0"
MCAP_MAGIC = b"\x89MCAP0\r\n"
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
            BadInput: an unknown topic, or damage found while reading.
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
            yield from merge_messages([b.iter_messages(wanted, start_ns, end_ns) for b in self._backends])
        except BadInput:
            raise
        except Exception as exc:
            raise BadInput(self.path, f"damaged log, reading failed: {rosbags_problem(exc)}") from None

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
        raise BadInput(display, rosbags_problem(exc)) from None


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


def open_log(path: str | Path) -> Log:
    """Open a ROS 1 bag, a ROS 2 bag (folder or bare .db3/.mcap) or an MCAP file.

    Raises:
        BadInput: missing, empty, truncated, unindexed or otherwise unreadable logs.
    """
    p = Path(path)
    if not p.exists():
        raise BadInput(p, "no such file or folder")
    if p.is_dir():
        return _open_ros2_folder(p)
    if p.stat().st_size == 0:
        raise BadInput(p, "empty file (0 bytes)")
    suffix = p.suffix if p.suffix in (".bag", *STORAGE_SUFFIXES) else _sniff(p)
    if suffix == ".bag":
        return Log(p, "ros1", [_rosbags(p, [p], "ros1")])
    if suffix == ".db3":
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
