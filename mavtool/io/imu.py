"""Streaming IMU samples out of a log (sensor_msgs/Imu topics), or out of a plain table.

Inputs:

- a ROS 1 bag, ROS 2 bag or MCAP file (:func:`mavtool.io.log.open_log`) with
  ``sensor_msgs/msg/Imu`` topics: separate accelerometer and gyroscope topics (realsense-ros
  ``/camera/accel/sample`` and ``/camera/gyro/sample``, each at its native rate) or one united
  topic (``/camera/imu``). Topics are found by role when not given (:func:`choose_topics`).
- a csv or npz table (:mod:`mavtool.io.imu_table`).

Units: accelerations in m/s^2, angular rates in rad/s, in the IMU frame I of the messages;
stamps are header stamps in int64 ns.

Memory: samples go into numpy arrays preallocated from the topic counts of the log index
(8 bytes of stamp + 24 per sensor kept, per message), never into Python lists of floats.
Payloads are decoded in blocks (:func:`mavtool.io.cdr.decode_imu_block`) when the fixed layout
of sensor_msgs/Imu (constant frame_id length) is confirmed against the generic decoder on
the first message of each block; other messages go through ``Message.decode()``.

Checks of the samples (stamps, held samples of a united topic, NaN, magnitude):
:mod:`mavtool.io.imu_checks`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mavtool.errors import BadInput
from mavtool.io.cdr import ImuLayout, decode_imu_block, imu_layout_candidates
from mavtool.io.roles import pick_topic

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

IMU_TYPE = "sensor_msgs/msg/Imu"
#: roles of sensor_msgs/Imu topics (:func:`mavtool.io.roles.topic_role`)
IMU_ROLES = ("imu", "accel", "gyro")
_BLOCK = 1 << 14


@dataclass(frozen=True)
class ImuSeries:
    """One sensor's samples: stamps t_ns (n,) int64 ns, values (n, 3) in m/s^2 or rad/s (frame I)."""

    sensor: str
    topic: str | None
    t_ns: IntArray
    values: FloatArray
    held_removed: int = 0
    exact_duplicates_removed: int = 0


@dataclass(frozen=True)
class ImuStreams:
    """Accelerometer and gyroscope series of one input; ``united_topic`` when both came from one topic."""

    source: str
    accel: ImuSeries
    gyro: ImuSeries
    united_topic: str | None


def table_streams(path: str, t_ns: IntArray, accel: FloatArray, gyro: FloatArray) -> ImuStreams:
    """Streams of a table: both sensors at the same stamps t_ns (n,) ns, accel and gyro (n, 3)."""
    a = ImuSeries("accel", None, np.ascontiguousarray(t_ns), np.ascontiguousarray(accel, dtype=np.float64))
    g = ImuSeries("gyro", None, np.ascontiguousarray(t_ns), np.ascontiguousarray(gyro, dtype=np.float64))
    return ImuStreams(path, a, g, None)


def imu_sample(msg: Any) -> tuple[int, tuple[float, float, float], tuple[float, float, float]]:
    """(stamp ns, linear_acceleration xyz m/s^2, angular_velocity xyz rad/s) of one decoded sensor_msgs/Imu."""
    from mavtool.io.stamps import stamp_ns

    la, av = msg.linear_acceleration, msg.angular_velocity
    return stamp_ns(msg.header), (la.x, la.y, la.z), (av.x, av.y, av.z)


class _TopicAccumulator:
    """Collects one topic's samples into arrays preallocated from the index count.

    Only the sensors the topic is used for are kept (accel and/or gyro: 32 or 56 bytes a message).
    """

    def __init__(self, topic: str, count: int, keep_accel: bool, keep_gyro: bool, fast: bool = True) -> None:
        cap = max(count, 1)
        self.use_fast = fast
        self.topic = topic
        self.n = 0
        self.t = np.empty(cap, dtype=np.int64)
        self.accel = np.empty((cap if keep_accel else 0, 3))
        self.gyro = np.empty((cap if keep_gyro else 0, 3))
        self.keep_accel = keep_accel
        self.keep_gyro = keep_gyro
        self.pending: list[Any] = []
        self.layout: ImuLayout | None = None
        self.fast = 0
        self.slow = 0

    def _room(self, k: int) -> None:
        need = self.n + k
        if need > self.t.size:
            size = max(need, int(self.t.size * 1.25) + 1)
            self.t = np.resize(self.t, size)
            if self.keep_accel:
                self.accel = np.resize(self.accel, (size, 3))
            if self.keep_gyro:
                self.gyro = np.resize(self.gyro, (size, 3))

    def add(self, msg: Any) -> None:
        self.pending.append(msg)
        if len(self.pending) >= _BLOCK:
            self.flush()

    def _confirm_layout(self, msg: Any) -> ImuLayout | None:
        if not self.use_fast:
            return None
        ref = imu_sample(msg.decode())
        for cand in imu_layout_candidates(msg.raw):
            t, a, g = decode_imu_block([msg.raw], cand)
            if int(t[0]) == ref[0] and tuple(a[0].tolist()) == ref[1] and tuple(g[0].tolist()) == ref[2]:
                return cand
        return None

    def _store(self, i: int, t: IntArray, a: FloatArray, g: FloatArray) -> None:
        k = t.size
        self.t[i : i + k] = t
        if self.keep_accel:
            self.accel[i : i + k] = a
        if self.keep_gyro:
            self.gyro[i : i + k] = g

    def flush(self) -> None:
        msgs, self.pending = self.pending, []
        if not msgs:
            return
        self._room(len(msgs))
        size = len(msgs[0].raw)
        # confirm the fixed layout against the generic decoder on the first message of every block
        layout = self.layout = self._confirm_layout(msgs[0])
        if layout is not None and all(len(m.raw) == size for m in msgs):
            t, a, g = decode_imu_block([m.raw for m in msgs], layout)
            self.fast += len(msgs)
        else:  # frame_id length varies or an unknown layout: the generic decoder, message by message
            rows = [imu_sample(m.decode()) for m in msgs]
            t = np.array([r[0] for r in rows], dtype=np.int64)
            a = np.array([r[1] for r in rows], dtype=np.float64)
            g = np.array([r[2] for r in rows], dtype=np.float64)
            self.slow += len(msgs)
        self._store(self.n, t, a, g)
        self.n += len(msgs)

    def arrays(self) -> tuple[IntArray, FloatArray, FloatArray]:
        self.flush()
        return self.t[: self.n], self.accel[: self.n], self.gyro[: self.n]


def choose_topics(
    log: Any, accel_topic: str | None, gyro_topic: str | None, imu_topic: str | None
) -> tuple[str | None, str | None, str | None]:
    """(accel, gyro, united) topics: as given (each checked: in the log, sensor_msgs/Imu, with
    messages), else by role (one ``accel`` and one ``gyro`` topic, else the one united ``imu``
    topic, else the one sensor_msgs/Imu topic); BadInput when none or ambiguous."""
    path = log.path
    for given, param in ((accel_topic, "accel_topic"), (gyro_topic, "gyro_topic"), (imu_topic, "imu_topic")):
        if given is not None:
            pick_topic(log, IMU_ROLES, given, param=param, what="IMU", types=(IMU_TYPE,))
    if imu_topic is not None:
        return accel_topic, gyro_topic, imu_topic
    if accel_topic is None:
        cands = log.topics_by_role("accel")
        accel_topic = cands[0] if len(cands) == 1 else None
    if gyro_topic is None:
        cands = log.topics_by_role("gyro")
        gyro_topic = cands[0] if len(cands) == 1 else None
    if accel_topic is not None and gyro_topic is not None:
        return accel_topic, gyro_topic, None
    united = log.topics_by_role("imu")
    if len(united) == 1:
        return accel_topic, gyro_topic, united[0]
    imu_like = [n for n, t in log.topics.items() if t.msgtype == IMU_TYPE]
    if len(united) > 1 or len(imu_like) > 1:
        raise BadInput(path, f"several IMU topics ({', '.join(imu_like)})",
                       hint="choose with {imu_topic} or {accel_topic}/{gyro_topic}")
    if len(imu_like) == 1:
        return accel_topic, gyro_topic, imu_like[0]
    raise BadInput(path, "no sensor_msgs/Imu topic in the log", hint="give {imu_topic} or {accel_topic}/{gyro_topic}")


class ImuCollector:
    """The accel and gyro samples of a log's IMU topics, fed message by message (:meth:`add`) by
    a pass over the log that may read other topics too; :meth:`streams` gives the result.

    Topics as :func:`choose_topics` picks them, checked (sensor_msgs/Imu, with messages).
    ``fast``: decode fixed-layout payloads in blocks (:mod:`mavtool.io.cdr`); False sends
    every message through the generic decoder.
    """

    def __init__(self, log: Any, accel_topic: str | None = None, gyro_topic: str | None = None,
                 imu_topic: str | None = None, fast: bool = True) -> None:
        a_t, g_t, u_t = choose_topics(log, accel_topic, gyro_topic, imu_topic)
        self.topics = [t for t in dict.fromkeys((a_t, g_t, u_t)) if t is not None]
        for t in self.topics:
            mt = log.topics[t].msgtype
            if mt != IMU_TYPE:
                raise BadInput(log.path, f"message type is {mt or 'unknown'}, expected {IMU_TYPE}", t)
            if log.topics[t].count == 0:
                raise BadInput(log.path, "topic has no messages", t)
        self.accel_src = a_t if a_t is not None else u_t
        self.gyro_src = g_t if g_t is not None else u_t
        self.united = u_t
        self.count = sum(log.topics[t].count for t in self.topics)
        self.path = str(log.path)
        self._accs = {t: _TopicAccumulator(t, log.topics[t].count, t == self.accel_src, t == self.gyro_src, fast)
                      for t in self.topics}

    def add(self, msg: Any) -> None:
        """One message of one of :attr:`topics` (as the log stores it: topic, raw payload)."""
        self._accs[msg.topic].add(msg)

    def streams(self) -> ImuStreams:
        arrays = {t: acc.arrays() for t, acc in self._accs.items()}

        def series(sensor: str, topic: str) -> ImuSeries:
            t, a, g = arrays[topic]
            return ImuSeries(sensor, topic, t, a if sensor == "accel" else g)

        assert self.accel_src is not None and self.gyro_src is not None
        return ImuStreams(self.path, series("accel", self.accel_src), series("gyro", self.gyro_src), self.united)


def read_imu_log(
    path: str | Path,
    accel_topic: str | None = None,
    gyro_topic: str | None = None,
    imu_topic: str | None = None,
    show_progress: bool = False,
    fast: bool = True,
) -> ImuStreams:
    """Stream accel and gyro samples out of a log (one pass over the wanted topics, :class:`ImuCollector`)."""
    from mavtool.io.log import open_log
    from mavtool.progress import progress

    with open_log(path) as log:
        col = ImuCollector(log, accel_topic, gyro_topic, imu_topic, fast)
        col.path = str(path)
        stream: Iterator[Any] = log.messages(col.topics)
        for msg in progress(stream, length=col.count, label="reading IMU", enabled=show_progress):
            col.add(msg)
    return col.streams()


def read_imu(
    path: str | Path,
    accel_topic: str | None = None,
    gyro_topic: str | None = None,
    imu_topic: str | None = None,
    show_progress: bool = False,
) -> ImuStreams:
    """IMU samples from a log, csv or npz (by file name; logs are sniffed by :mod:`mavtool.io.log`).

    The topics of a log as :func:`choose_topics` picks them; tables by :mod:`mavtool.io.imu_table`.
    """
    from mavtool.io.imu_table import read_imu_csv, read_imu_npz

    p = Path(path)
    if not p.exists():
        raise BadInput(p, "no such file or folder")
    if p.is_file() and p.suffix.lower() == ".npz":
        return read_imu_npz(p)
    if p.is_file() and p.suffix.lower() in (".csv", ".txt"):
        return read_imu_csv(p)
    return read_imu_log(p, accel_topic, gyro_topic, imu_topic, show_progress)
