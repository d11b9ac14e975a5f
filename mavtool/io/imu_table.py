"""IMU samples from plain tables: csv with a header row, or npz.

Columns ``t, ax, ay, az, gx, gy, gz`` (t in s; or ``t_ns`` in integer ns; EuRoC's
``#timestamp [ns], w_RS_S_x.., a_RS_S_x..`` names work too); an npz may hold ``accel`` and
``gyro`` as (n, 3) arrays instead of the six columns. Units: m/s^2 and rad/s; both sensors
share the table's stamps.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from mavtool.errors import BadInput
from mavtool.io.bounds import MAX_ABS_STAMP_S
from mavtool.io.imu import ImuStreams, table_streams
from mavtool.io.textfile import check_utf8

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


#: longest header line taken (a file without a line break in its first MiB is no csv)
_MAX_HEADER = 1 << 20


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
        raise BadInput(path, where or f"csv does not parse: {' '.join(str(exc).split())}") from exc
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
        raise BadInput(p, f"cannot read: {exc.strerror or exc}") from exc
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
        bad_t = ~(np.isfinite(t_s) & (np.abs(t_s) < MAX_ABS_STAMP_S))
        if np.any(bad_t):
            k = int(np.flatnonzero(bad_t)[0])
            raise BadInput(p, f"line {_line_of_row(p, k)}: time {float(t_s[k])!r} s is not a finite stamp (|t| < {MAX_ABS_STAMP_S:g} s; "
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
    return table_streams(str(p), np.asarray(t_ns, dtype=np.int64), vals[:, :3], vals[:, 3:])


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
        raise BadInput(p, f"not a readable npz: {' '.join(str(exc).split())[:200]}") from exc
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
                bad_t = ~(np.isfinite(t_s) & (np.abs(t_s) < MAX_ABS_STAMP_S))
                if np.any(bad_t):
                    k = int(np.flatnonzero(bad_t)[0])
                    raise BadInput(p, f"npz 't' row {k}: {float(t_s[k])!r} s is not a finite stamp (|t| < {MAX_ABS_STAMP_S:g} s)")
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
        raise BadInput(p, f"npz arrays are not usable: {' '.join(str(exc).split())[:200]}") from exc
    t_ns = t_ns.ravel()
    if accel.shape != (t_ns.size, 3) or gyro.shape != (t_ns.size, 3):
        raise BadInput(p, f"npz arrays disagree in length: t {t_ns.shape}, accel {accel.shape}, gyro {gyro.shape}")
    return table_streams(str(p), t_ns, accel, gyro)
