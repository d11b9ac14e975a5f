"""Streaming IMU samples out of a log or a plain table, and checking their stamps.

Inputs:

- a ROS 1 bag, ROS 2 bag or MCAP file (:func:`mavtool.io.log.open_log`) with
  ``sensor_msgs/msg/Imu`` topics: separate accelerometer and gyroscope topics (realsense-ros
  ``/camera/accel/sample`` and ``/camera/gyro/sample``, each at its native rate) or one united
  topic (``/camera/imu``). Topics are found by role when not given.
- a csv with a header row, or an npz, holding ``t, ax, ay, az, gx, gy, gz`` (t in s; or ``t_ns``
  in integer ns; EuRoC's ``#timestamp [ns], w_RS_S_x.., a_RS_S_x..`` names work too). npz may
  hold ``accel`` and ``gyro`` as (n, 3) arrays instead of the six columns.

Units: accelerations in m/s^2, angular rates in rad/s, in the IMU frame I of the messages;
stamps are header stamps in int64 ns.

Memory: samples go into numpy arrays preallocated from the topic counts of the log index
(8 bytes of stamp + 24 per sensor kept, per message), never into Python lists of floats. Payloads are decoded in blocks
with ``np.frombuffer`` when the fixed layout of sensor_msgs/Imu (constant frame_id length) is
confirmed against the generic decoder on the first message of each block; other messages go
through ``Message.decode()``.

A united topic made by realsense-ros ``unite_imu_method: copy`` repeats the last value of the
slower sensor at every sample of the other one. A sensor of a united topic (or of a table)
whose rows repeat the previous row exactly (all three axes) in more than ``held_fraction`` of
the samples is taken to be held:
the repeats are removed and each value keeps the stamp of its first appearance (the very first
row is dropped too: its value may have been sampled before the united topic started).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mavtool.errors import BadInput
from mavtool.io.textfile import check_utf8

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

IMU_TYPE = "sensor_msgs/msg/Imu"
TABLE_SUFFIXES = (".csv", ".txt", ".npz")
_BLOCK = 1 << 14
#: float64 index of angular_velocity / linear_acceleration among Imu's 37 doubles
_GYRO_AT = 13
_ACCEL_AT = 25
_N_DOUBLES = 37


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


@dataclass(frozen=True)
class StampReport:
    """Checks of one series' stamps.

    rate_hz: mean sample rate inside the gap-free segments; dt_median_s: median interval;
    jitter_rel: std / median of the intervals that are not gaps; gaps: intervals longer than
    ``gap_factor`` x median; dropped_samples: sum over gaps of round(gap / median) - 1;
    segments: [start, stop) sample indices of the gap-free pieces.
    """

    n_samples: int
    duration_s: float
    rate_hz: float
    dt_median_s: float
    jitter_rel: float
    n_gaps: int
    largest_gap_s: float
    largest_gap_at_s: float | None
    dropped_samples: int
    gap_factor: float
    segments: tuple[tuple[int, int], ...]

    def as_dict(self) -> dict[str, Any]:
        return {
            "n_samples": self.n_samples,
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz,
            "dt_median_s": self.dt_median_s,
            "jitter_rel": self.jitter_rel,
            "n_gaps": self.n_gaps,
            "largest_gap_s": self.largest_gap_s,
            "largest_gap_at_s": self.largest_gap_at_s,
            "dropped_samples": self.dropped_samples,
            "gap_factor": self.gap_factor,
            "n_segments": len(self.segments),
            "longest_segment_s": max((b - a - 1) for a, b in self.segments) * self.dt_median_s
            if self.segments
            else 0.0,
        }


# ---------------------------------------------------------------------------------------
# stamp checks and held samples
# ---------------------------------------------------------------------------------------
def remove_duplicates(series: ImuSeries, path: str, held_fraction: float) -> ImuSeries:
    """Drop exact duplicate messages (same stamp and values) and held samples of a united topic.

    Raises BadInput when two different samples share a stamp.
    """
    t, v = series.t_ns, series.values
    if t.size < 2:
        return series
    same_row = np.all(v[1:] == v[:-1], axis=1)
    same_t = t[1:] == t[:-1]
    clash = same_t & ~same_row
    if np.any(clash):
        i = int(np.flatnonzero(clash)[0]) + 1
        raise BadInput(
            path, f"two different samples share the stamp {t[i] * 1e-9:.9f} s (sample {i}): time does not advance",
            series.topic,
        )
    exact = same_t & same_row
    keep = np.concatenate([[True], ~exact])
    n_exact = int(exact.sum())
    held = 0
    rep = same_row & ~same_t
    if rep.size and rep.mean() > held_fraction:
        keep &= np.concatenate([[True], ~rep])
        # the first row of a united topic may carry a value sampled before the topic started
        # (stamped too late): only later values appear at their own sample stamp
        keep[0] = False
        held = int(rep.sum()) + 1
    if n_exact == 0 and held == 0:
        return series
    return ImuSeries(series.sensor, series.topic, t[keep], v[keep], held, n_exact)


def check_stamps(
    t_ns: IntArray, path: str, topic: str | None, gap_factor: float = 1.5, gaps: str = "split"
) -> StampReport:
    """Check order, gaps, dropped samples and jitter of stamps (int ns, one sensor).

    gaps: 'split' (return the gap-free segments) or 'refuse' (BadInput when there is any gap).
    Raises BadInput when time goes backwards or does not advance, or on a refused gap.
    """
    n = int(t_ns.size)
    if n < 3:
        raise BadInput(path, f"only {n} samples: too short for any Allan deviation", topic)
    dt = np.diff(t_ns)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        i = int(back[0])
        what = "goes backwards" if dt[i] < 0 else "does not advance"
        raise BadInput(
            path,
            f"time {what} at sample {i + 1}: stamp {t_ns[i + 1] * 1e-9:.9f} s after {t_ns[i] * 1e-9:.9f} s",
            topic,
        )
    dt_s = dt * 1e-9
    med = float(np.median(dt_s))
    is_gap = dt_s > gap_factor * med
    n_gaps = int(is_gap.sum())
    t0 = t_ns[0]
    largest = float(dt_s.max())
    largest_at = float((t_ns[int(np.argmax(dt_s))] - t0) * 1e-9) if n_gaps else None
    dropped = int(np.sum(np.maximum(np.round(dt_s[is_gap] / med) - 1, 0)))
    if n_gaps and gaps == "refuse":
        raise BadInput(
            path,
            f"{n_gaps} gap(s) in the stamps (largest {largest:.4g} s at {largest_at:.6g} s from the start, "
            f"~{dropped} dropped samples at {1 / med:.5g} Hz): refusing to average over them "
            "(use --gaps split to pool the gap-free segments)",
            topic,
        )
    if gaps not in ("split", "refuse"):
        raise ValueError(f"gaps must be 'split' or 'refuse', got {gaps!r}")
    cuts = np.flatnonzero(is_gap) + 1
    starts = np.concatenate([[0], cuts])
    stops = np.concatenate([cuts, [n]])
    segments = tuple((int(a), int(b)) for a, b in zip(starts.tolist(), stops.tolist(), strict=True))
    good = dt_s[~is_gap]
    rate = float(1.0 / good.mean()) if good.size else float("nan")
    jitter = float(good.std() / med) if good.size else float("nan")
    return StampReport(
        n_samples=n,
        duration_s=float((t_ns[-1] - t0) * 1e-9),
        rate_hz=rate,
        dt_median_s=med,
        jitter_rel=jitter,
        n_gaps=n_gaps,
        largest_gap_s=largest if n_gaps else 0.0,
        largest_gap_at_s=largest_at,
        dropped_samples=dropped,
        gap_factor=gap_factor,
        segments=segments,
    )


def check_finite(series: ImuSeries, path: str) -> None:
    """BadInput naming the first sample with NaN or inf."""
    bad = ~np.all(np.isfinite(series.values), axis=1)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise BadInput(
            path,
            f"{series.sensor} sample {i} (stamp {series.t_ns[i] * 1e-9:.9f} s) is NaN or inf "
            f"({int(bad.sum())} such samples)",
            series.topic,
        )


def check_varies(series: ImuSeries, path: str) -> None:
    """BadInput when every sample of the series, or every sample of one axis, is the same value:
    a constant signal has no noise to identify (its Allan deviation is zero)."""
    v = series.values
    if v.shape[0] < 2:
        return
    if bool(np.all(v == v[0])):
        raise BadInput(path, f"{series.sensor}: all {v.shape[0]} samples are equal ({', '.join(f'{x:g}' for x in v[0])}): "
                             "a constant signal has no noise to identify", series.topic)
    stuck = np.flatnonzero(np.all(v == v[0], axis=0))
    if stuck.size:
        k = int(stuck[0])
        raise BadInput(path, f"{series.sensor} {'xyz'[k]}: the samples do not vary (all {v[0, k]:g}): "
                             "a constant signal has no noise to identify", series.topic)


#: |value| above which a sample is not a measurement (accel m/s^2 ~ 10^4 g, gyro rad/s ~ 1600 rev/s)
ABSURD = {"accel": 1e5, "gyro": 1e4}


def check_magnitude(series: ImuSeries, path: str) -> None:
    """BadInput naming the first sample whose magnitude no IMU measures (:data:`ABSURD`)."""
    limit = ABSURD.get(series.sensor, 1e5)
    big = np.any(np.abs(series.values) > limit, axis=1)
    if np.any(big):
        i = int(np.flatnonzero(big)[0])
        unit = "m/s^2" if series.sensor == "accel" else "rad/s"
        raise BadInput(
            path,
            f"{series.sensor} sample {i} (stamp {series.t_ns[i] * 1e-9:.9f} s) is {np.abs(series.values[i]).max():.3g} "
            f"{unit}: not a measurement (above {limit:g} {unit}; {int(big.sum())} samples above it)",
            series.topic,
        )


# ---------------------------------------------------------------------------------------
# plain tables: csv / npz
# ---------------------------------------------------------------------------------------
_TIME_S = ("t", "t_s", "time", "time_s", "timestamp_s", "stamp")
_TIME_NS = ("t_ns", "timestamp_ns", "timestamp", "stamp_ns", "time_ns")
_ACCEL = (("ax", "ay", "az"), ("a_rs_s_x", "a_rs_s_y", "a_rs_s_z"), ("acc_x", "acc_y", "acc_z"))
_GYRO = (("gx", "gy", "gz"), ("w_rs_s_x", "w_rs_s_y", "w_rs_s_z"), ("gyr_x", "gyr_y", "gyr_z"))


def _norm(name: str) -> str:
    return name.strip().lstrip("#").split("[")[0].strip().lower()


def _pick(names: list[str], options: tuple[tuple[str, str, str], ...]) -> list[int] | None:
    for triple in options:
        if all(c in names for c in triple):
            return [names.index(c) for c in triple]
    return None


def _table_streams(path: str, t_ns: IntArray, accel: FloatArray, gyro: FloatArray) -> ImuStreams:
    a = ImuSeries("accel", None, np.ascontiguousarray(t_ns), np.ascontiguousarray(accel, dtype=np.float64))
    g = ImuSeries("gyro", None, np.ascontiguousarray(t_ns), np.ascontiguousarray(gyro, dtype=np.float64))
    return ImuStreams(path, a, g, None)


#: longest header line taken (a file without a line break in its first MiB is no csv)
_MAX_HEADER = 1 << 20
#: stamps in s that still fit int64 ns
_MAX_T_S = 9.2e9


def _data_lines(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, text) of the data rows as ``np.loadtxt`` counts them: below the header,
    comments (from '#') cut off, blank lines skipped. Only for locating an error."""
    with path.open(encoding="utf-8") as fh:
        fh.readline()
        for no, raw in enumerate(fh, start=2):
            text = raw.split("#", 1)[0]
            if text.strip():
                yield no, text


def _line_of_row(path: Path, row: int) -> int:
    """The line number of data row ``row`` (0-based) of a csv."""
    for k, (no, _text) in enumerate(_data_lines(path)):
        if k == row:
            return no
    return -1


def _locate_parse_error(path: Path, delim: str | None, names: list[str], cols: list[int], int_cols: set[int]) -> str | None:
    """'line N: ...' for the first data row whose used cells are missing or not numbers (None if none is)."""
    for no, text in _data_lines(path):
        cells = text.split(delim) if delim else text.split()
        if len(cells) <= max(cols):
            return f"line {no}: {len(cells)} cells, the header names {len(names)} columns"
        for c in cols:
            cell = cells[c].strip()
            try:
                int(cell) if c in int_cols else float(cell)
            except ValueError:
                kind = "a whole number of ns" if c in int_cols else "a number"
                shown = cell if len(cell) <= 40 else cell[:37] + "..."
                return f"line {no}, column {names[c]!r}: {shown!r} is not {kind}"
    return None


def _load_columns(path: Path, delim: str | None, names: list[str], cols: list[int], dtype: type) -> np.ndarray:
    """Columns ``cols`` of the csv below its header as a (rows, len(cols)) array; BadInput naming the line."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": checked by the caller
            out: np.ndarray = np.loadtxt(path, delimiter=delim, skiprows=1, usecols=cols, dtype=dtype, ndmin=2, encoding="utf-8")
    except (ValueError, OverflowError) as exc:
        where = _locate_parse_error(path, delim, names, cols, set(cols) if dtype is np.int64 else set())
        raise BadInput(path, where or f"csv does not parse: {' '.join(str(exc).split())}") from None
    return np.asarray(out)


def read_imu_csv(path: str | Path) -> ImuStreams:
    """Samples from a csv with a header row naming t (s) or t_ns, ax..az, gx..gz.

    Raises:
        BadInput (naming the file and the line): not UTF-8 text, no header, a cell that is not a
        number, a missing cell, no data rows, NaN or inf, a stamp out of range, time going backwards.
    """
    p = Path(path)
    check_utf8(p)
    try:
        with p.open(encoding="utf-8") as fh:
            header = fh.readline(_MAX_HEADER)
    except OSError as exc:
        raise BadInput(p, f"cannot read: {exc.strerror or exc}") from None
    if len(header) >= _MAX_HEADER and not header.endswith("\n"):
        raise BadInput(p, "the first line is longer than 1 MiB: not a csv header")
    delim = "," if "," in header else None
    names = [_norm(c) for c in (header.split(",") if delim else header.split())]
    ia, ig = _pick(names, _ACCEL), _pick(names, _GYRO)
    it_s = next((names.index(c) for c in _TIME_S if c in names), None)
    it_ns = next((names.index(c) for c in _TIME_NS if c in names), None)
    if ia is None or ig is None or (it_s is None and it_ns is None):
        shown = str(names[:12])[:200] + (" ..." if len(names) > 12 else "")
        raise BadInput(p, f"csv header must name t (or t_ns), ax, ay, az, gx, gy, gz; found {shown}")
    if it_s is not None:
        table = _load_columns(p, delim, names, [it_s, *ia, *ig], np.float64)
        t_s, vals = table[:, 0], table[:, 1:]
        bad_t = ~(np.isfinite(t_s) & (np.abs(t_s) < _MAX_T_S))
        if np.any(bad_t):
            k = int(np.flatnonzero(bad_t)[0])
            raise BadInput(p, f"line {_line_of_row(p, k)}: time {float(t_s[k])!r} s is not a finite stamp (|t| < {_MAX_T_S:g} s; "
                              "stamps in ns go in a column named t_ns)")
        t_ns = np.round(t_s * 1e9).astype(np.int64)
    else:
        assert it_ns is not None
        t_ns = _load_columns(p, delim, names, [it_ns], np.int64)[:, 0]
        vals = _load_columns(p, delim, names, [*ia, *ig], np.float64)
    if t_ns.size == 0:
        raise BadInput(p, "no data rows below the header")
    bad = ~np.all(np.isfinite(vals), axis=1)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        cols = [names[c] for c, ok in zip([*ia, *ig], np.isfinite(vals[k]), strict=True) if not ok]
        raise BadInput(p, f"line {_line_of_row(p, k)}: {', '.join(cols)} NaN or inf ({int(bad.sum())} rows with NaN or inf)")
    back = np.flatnonzero(np.diff(t_ns) < 0)
    if back.size:
        k = int(back[0]) + 1
        raise BadInput(p, f"line {_line_of_row(p, k)}: time goes backwards "
                          f"({t_ns[k] * 1e-9:.9f} s after {t_ns[k - 1] * 1e-9:.9f} s)")
    return _table_streams(str(p), np.asarray(t_ns, dtype=np.int64), vals[:, :3], vals[:, 3:])


def read_imu_npz(path: str | Path) -> ImuStreams:
    """Samples from an npz with t (s) or t_ns and ax..gz (or accel, gyro as (n, 3)).

    Raises:
        BadInput: not an npz, missing or non-numeric arrays, lengths that disagree, a stamp that
        is not finite or out of range.
    """
    import zipfile
    import zlib

    p = Path(path)
    try:
        z = np.load(p, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise BadInput(p, f"not a readable npz: {' '.join(str(exc).split())[:200]}") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise BadInput(p, "not an npz archive (a single .npy array)")
    try:
        with z:
            keys = list(z.keys())
            if "t_ns" in keys:
                t_raw = np.asarray(z["t_ns"])
                if t_raw.dtype.kind not in "iu":
                    raise BadInput(p, f"npz 't_ns' must hold integers (ns), has dtype {t_raw.dtype}")
                t_ns = t_raw.astype(np.int64)
            elif "t" in keys:
                t_s = np.asarray(z["t"], dtype=np.float64).ravel()
                bad_t = ~(np.isfinite(t_s) & (np.abs(t_s) < _MAX_T_S))
                if np.any(bad_t):
                    k = int(np.flatnonzero(bad_t)[0])
                    raise BadInput(p, f"npz 't' row {k}: {float(t_s[k])!r} s is not a finite stamp (|t| < {_MAX_T_S:g} s)")
                t_ns = np.round(t_s * 1e9).astype(np.int64)
            else:
                raise BadInput(p, f"npz needs 't' (s) or 't_ns'; keys: {keys[:20]}")
            if "accel" in keys and "gyro" in keys:
                accel, gyro = np.asarray(z["accel"], np.float64), np.asarray(z["gyro"], np.float64)
            elif all(k in keys for k in ("ax", "ay", "az", "gx", "gy", "gz")):
                accel = np.stack([np.asarray(z[k], np.float64).ravel() for k in ("ax", "ay", "az")], axis=1)
                gyro = np.stack([np.asarray(z[k], np.float64).ravel() for k in ("gx", "gy", "gz")], axis=1)
            else:
                raise BadInput(p, f"npz needs ax, ay, az, gx, gy, gz (or accel, gyro); keys: {keys[:20]}")
    except (OSError, ValueError, TypeError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise BadInput(p, f"npz arrays are not usable: {' '.join(str(exc).split())[:200]}") from None
    t_ns = t_ns.ravel()
    if accel.shape != (t_ns.size, 3) or gyro.shape != (t_ns.size, 3):
        raise BadInput(p, f"npz arrays disagree in length: t {t_ns.shape}, accel {accel.shape}, gyro {gyro.shape}")
    return _table_streams(str(p), t_ns, accel, gyro)


# ---------------------------------------------------------------------------------------
# logs
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ImuLayout:
    """Fixed layout of one serialized sensor_msgs/Imu: family ('cdr' | 'ros1'), size, float64 offset."""

    family: str
    size: int
    doubles_at: int


def layout_candidates(raw: bytes) -> list[ImuLayout]:
    """Fixed layouts consistent with the size of ``raw`` (CDR little-endian and ROS 1)."""
    out: list[ImuLayout] = []
    if len(raw) < 16:
        return out
    (n_str,) = struct.unpack_from("<I", raw, 12)
    # ROS 1: seq u32, sec u32, nsec u32, string (u32 length + bytes), 37 float64 packed
    k1 = 16 + n_str
    if len(raw) == k1 + 8 * _N_DOUBLES:
        out.append(ImuLayout("ros1", len(raw), k1))
    # CDR LE: 4-byte encapsulation, sec i32, nsec u32, string (u32 length incl. NUL), align 8
    if raw[:4] == b"\x00\x01\x00\x00":
        k2 = 16 + n_str
        k2 += (-(k2 - 4)) % 8
        if len(raw) == k2 + 8 * _N_DOUBLES:
            out.append(ImuLayout("cdr", len(raw), k2))
    return out


def decode_block(raws: list[bytes], layout: ImuLayout) -> tuple[IntArray, FloatArray, FloatArray]:
    """(stamp ns (n,), accel (n, 3), gyro (n, 3)) of same-size payloads with ``layout``."""
    buf = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), layout.size)
    sec_dtype = "<i4" if layout.family == "cdr" else "<u4"
    sec = np.ascontiguousarray(buf[:, 4:8]).view(sec_dtype).ravel().astype(np.int64)
    nsec = np.ascontiguousarray(buf[:, 8:12]).view("<u4").ravel().astype(np.int64)
    d = np.ascontiguousarray(buf[:, layout.doubles_at :]).view("<f8")
    return sec * 1_000_000_000 + nsec, d[:, _ACCEL_AT : _ACCEL_AT + 3], d[:, _GYRO_AT : _GYRO_AT + 3]


def decode_generic(msg: Any) -> tuple[int, tuple[float, float, float], tuple[float, float, float]]:
    """(stamp ns, accel xyz, gyro xyz) of one decoded sensor_msgs/Imu object."""
    from mavtool.io.stamps import stamp_ns

    la, av = msg.linear_acceleration, msg.angular_velocity
    return stamp_ns(msg.header), (la.x, la.y, la.z), (av.x, av.y, av.z)


class _TopicAccumulator:
    """Collects one topic's samples into arrays preallocated from the index count.

    Only the sensors the topic is used for are kept (accel and/or gyro: 32 or 56 bytes a message).
    """

    def __init__(self, topic: str, count: int, keep_accel: bool, keep_gyro: bool) -> None:
        cap = max(count, 1)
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
        ref = decode_generic(msg.decode())
        for cand in layout_candidates(msg.raw):
            t, a, g = decode_block([msg.raw], cand)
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
            t, a, g = decode_block([m.raw for m in msgs], layout)
            self.fast += len(msgs)
        else:  # frame_id length varies or an unknown layout: the generic decoder, message by message
            rows = [decode_generic(m.decode()) for m in msgs]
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
    """(accel, gyro, united) topics: as given, else by role; BadInput when none or ambiguous."""
    path = log.path
    for t in (accel_topic, gyro_topic, imu_topic):
        if t is not None and t not in log.topics:
            have = ", ".join(log.topics) or "none"
            raise BadInput(path, f"no such topic in the log (topics: {have})", t)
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
        raise BadInput(
            path, f"several IMU topics ({', '.join(imu_like)}): choose with --imu-topic or --accel-topic/--gyro-topic"
        )
    if len(imu_like) == 1:
        return accel_topic, gyro_topic, imu_like[0]
    raise BadInput(path, "no sensor_msgs/Imu topic in the log (give --imu-topic or --accel-topic/--gyro-topic)")


def read_imu_log(
    path: str | Path,
    accel_topic: str | None = None,
    gyro_topic: str | None = None,
    imu_topic: str | None = None,
    show_progress: bool = False,
) -> ImuStreams:
    """Stream accel and gyro samples out of a log (one pass over the wanted topics)."""
    from mavtool.io.log import open_log
    from mavtool.progress import progress

    with open_log(path) as log:
        a_t, g_t, u_t = choose_topics(log, accel_topic, gyro_topic, imu_topic)
        wanted = [t for t in dict.fromkeys((a_t, g_t, u_t)) if t is not None]
        for t in wanted:
            mt = log.topics[t].msgtype
            if mt != IMU_TYPE:
                raise BadInput(log.path, f"message type is {mt or 'unknown'}, expected {IMU_TYPE}", t)
            if log.topics[t].count == 0:
                raise BadInput(log.path, "topic has no messages", t)
        accel_src = a_t if a_t is not None else u_t
        gyro_src = g_t if g_t is not None else u_t
        accs = {t: _TopicAccumulator(t, log.topics[t].count, t == accel_src, t == gyro_src) for t in wanted}
        total = sum(log.topics[t].count for t in wanted)
        stream: Iterator[Any] = log.messages(wanted)
        for msg in progress(stream, length=total, label="reading IMU", enabled=show_progress):
            accs[msg.topic].add(msg)
        arrays = {t: acc.arrays() for t, acc in accs.items()}
    src = str(path)

    def series(sensor: str, topic: str) -> ImuSeries:
        t, a, g = arrays[topic]
        return ImuSeries(sensor, topic, t, a if sensor == "accel" else g)

    assert accel_src is not None and gyro_src is not None
    return ImuStreams(src, series("accel", accel_src), series("gyro", gyro_src), u_t)


def read_imu(
    path: str | Path,
    accel_topic: str | None = None,
    gyro_topic: str | None = None,
    imu_topic: str | None = None,
    show_progress: bool = False,
) -> ImuStreams:
    """IMU samples from a log, csv or npz (by file name; logs are sniffed by :mod:`mavtool.io.log`)."""
    p = Path(path)
    if not p.exists():
        raise BadInput(p, "no such file or folder")
    if p.is_file() and p.suffix.lower() == ".npz":
        return read_imu_npz(p)
    if p.is_file() and p.suffix.lower() in (".csv", ".txt"):
        return read_imu_csv(p)
    return read_imu_log(p, accel_topic, gyro_topic, imu_topic, show_progress)
