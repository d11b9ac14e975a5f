"""Writing ROS 1 bags, ROS 2 bags and MCAP files through one interface, atomically.

:class:`LogWriter` ``(path, fmt, compression)`` with ``add_topic`` / ``write`` /
``write_fixed_batch`` / ``add_metadata`` / ``close``:

- ``mcap``: a plain MCAP file written by :class:`mavtool.io.mcap_records.McapFile`
  (profile ``ros2``, ``ros2msg`` schemas generated from rosbags' ROS 2 Humble typestore,
  CDR payloads, zstd or lz4 chunks, indexed).
- ``ros1``: rosbags' ``rosbag1.Writer`` with lz4 (or bz2) chunks; payloads are ROS 1
  serialised (:mod:`mavtool.io.serialize`).
- ``ros2``: rosbags' ``rosbag2.Writer``, storage ``mcap`` with zstd chunk compression,
  bag version 9; metadata goes to ``custom_data`` in ``metadata.yaml``.

The output appears only at ``close()``: everything is written to a temporary name beside
the destination and renamed into place (an existing output is replaced). ``abort()`` or an
exception inside ``with`` leaves no debris.

Messages are rosbags message objects of the ROS 2 typestore
(:data:`mavtool.io.serialize.TYPESTORE`) or already CDR-serialised bytes. Times are int64
nanoseconds (log time = publish time).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from mavtool.io.mcap_records import Compression, McapFile
from mavtool.io.output import defer, make_dirs, register_temp
from mavtool.io.serialize import ROS1_TYPESTORE, TYPESTORE, cdr_bytes, fixed_layout_payloads, ros1_bytes

Format = Literal["mcap", "ros1", "ros2"]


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
        self._mcap: McapFile | None = None
        self._bag: Any = None
        if fmt == "mcap":
            self._mcap = McapFile(self.tmp, self.compression, chunk_size)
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
            self._conn[name] = self._bag.add_connection(name, msgtype, typestore=ROS1_TYPESTORE)
        else:
            self._conn[name] = self._bag.add_connection(name, msgtype, typestore=TYPESTORE)

    def serialize(self, topic: str, msg: object) -> bytes:
        """CDR bytes of a message object of the topic's type."""
        return bytes(cdr_bytes(msg, self.topics[topic]))

    def write(self, topic: str, t_ns: int, msg: object | bytes) -> None:
        """Write one message (object of the ROS 2 typestore, or CDR bytes) at log time ``t_ns``.

        ROS 1 bags get the ROS 1 serialisation (:func:`mavtool.io.serialize.ros1_bytes`).
        """
        msgtype = self.topics[topic]
        self.counts[topic] += 1
        if self.fmt == "ros1":
            self._bag.write(self._conn[topic], int(t_ns), ros1_bytes(msg, msgtype))
            return
        cdr = msg if isinstance(msg, bytes | bytearray | memoryview) else cdr_bytes(msg, msgtype)
        if self._mcap is not None:
            self._mcap.add_message(self._conn[topic], int(t_ns), bytes(cdr))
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
        """Write n fixed-layout messages (see :func:`mavtool.io.serialize.fixed_layout_payloads`) at log times ``t_ns``."""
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
