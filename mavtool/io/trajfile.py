"""Trajectory files: TUM, EuRoC csv and KITTI, read and written.

Formats (positions in metres, orientation of the moving frame X in the world W):

- ``tum``: ``t x y z qx qy qz qw`` per line, t in seconds.
- ``euroc``: EuRoC csv, ``t[ns], px, py, pz, qw, qx, qy, qz[, ...]``; the ground truth
  ``state_groundtruth_estimate0/data.csv`` has 17 columns (velocity and biases follow and
  are ignored), an estimate csv the first 8.
- ``kitti``: 12 numbers per line, the first three rows of ``T_W_X`` row by row; stamps from
  an optional times file (one time in seconds per line), else the pose index.

Parsing is tolerant: ``#`` comment lines, blank lines, commas or any whitespace as
separators, a UTF-8 byte-order mark, CRLF line ends. A bad row is an error
(:class:`~mavtool.errors.BadInput`) naming the file and the line. Stamps must not go
backwards (repeated stamps occur in real ground truth, e.g. TUM fr2/desk, and are kept).

What an accepted file gives (and any other file is refused): at least one pose; every
stamp, position and quaternion finite; stamps non-decreasing and within the int64
nanosecond range (``|t| < MAX_ABS_STAMP_S``); positions within ``MAX_ABS_POSITION_M`` of the
origin; quaternions of norm >= ``MIN_QUATERNION_NORM`` (normalised where they are used); KITTI rotation blocks
orthonormal within ``ROTATION_TOLERANCE`` with a positive determinant.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Literal

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.io.bounds import MAX_ABS_POSITION_M, MAX_ABS_STAMP_S
from mavtool.io.output import atomic_write
from mavtool.trajectory import Trajectory

TrajFormat = Literal["tum", "euroc", "kitti"]
FORMATS: tuple[str, ...] = ("tum", "euroc", "kitti")

_SEP = re.compile(r"[,\s]+")

#: largest entry of |R^T R - I| of a KITTI rotation block (files printed with 6 digits are near 1e-6)
ROTATION_TOLERANCE = 1e-2
#: a quaternion shorter than this is no rotation (unit quaternions are stored; normalised where used)
MIN_QUATERNION_NORM = 1e-6


def _read_text(path: Path) -> str:
    """The text of ``path`` (UTF-8, an optional byte-order mark dropped); BadInput when it is not."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise BadInput(path, f"cannot read trajectory file ({exc.strerror or type(exc).__name__})") from exc
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise BadInput(path, f"not a UTF-8 text file (byte {exc.start}: 0x{raw[exc.start]:02x})") from exc


def _numeric_rows(path: Path) -> tuple[FloatArray, list[int]]:
    """Parse ``path`` into a float array of rows; return it and the file line number of each row."""
    lines = _read_text(path).splitlines()
    rows: list[str] = []
    numbers: list[int] = []
    for i, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s.startswith("#") or s.startswith("%"):
            continue
        rows.append(s)
        numbers.append(i)
    if not rows:
        raise BadInput(path, "no poses in trajectory file")
    # Fast path: all rows with the same number of fields, all numeric.
    fields = [_SEP.split(r.strip(", ")) for r in rows]
    width = len(fields[0])
    for r, n in zip(fields, numbers, strict=True):
        if len(r) != width:
            raise BadInput(path, f"line {n}: {len(r)} fields where the first row has {width}")
    try:
        data = np.array([v for r in fields for v in r], dtype=np.float64).reshape(len(rows), width)
    except ValueError as exc:
        for r, n in zip(fields, numbers, strict=True):
            try:
                np.array(r, dtype=np.float64)
            except ValueError as err:
                raise BadInput(path, f"line {n}: not a number in {' '.join(r)[:60]!r}") from err
        raise BadInput(path, f"not a table of numbers ({exc})") from exc
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        raise BadInput(path, f"line {numbers[int(np.argmax(bad))]}: NaN or infinite value")
    return data, numbers


def detect_format(path: str | os.PathLike[str]) -> TrajFormat:
    """Guess the format from the extension, the header and the column count."""
    p = Path(path)
    if p.suffix.lower() == ".csv":
        return "euroc"
    for k, line in enumerate(_read_text(p).splitlines(), 1):
        s = line.strip()
        if not s or s.startswith(("#", "%")):
            if "p_RS_R" in s or "[ns]" in s:
                return "euroc"
            continue
        cols = _SEP.split(s.strip(", "))
        n = len(cols)
        if n == 12:
            return "kitti"
        if n == 8:
            try:
                first = float(cols[0])
            except ValueError as exc:
                raise BadInput(p, f"line {k}: not a number in {s[:60]!r}") from exc
            return "euroc" if first > 1e14 else "tum"
        if n == 17:
            return "euroc"
        raise BadInput(p, f"cannot tell the trajectory format from {n} columns (TUM has 8, EuRoC csv 8 or 17, KITTI 12)")
    raise BadInput(p, "no poses in trajectory file")


def _check_increasing(path: Path, t: FloatArray, numbers: list[int]) -> None:
    far = ~(np.abs(t) < MAX_ABS_STAMP_S)
    if far.any():
        k = int(np.argmax(far))
        raise BadInput(path, f"line {numbers[k]}: stamp {float(t[k])!r} s is beyond the int64 nanosecond range "
                             f"(|t| < {MAX_ABS_STAMP_S:g} s)")
    dt = np.diff(t)
    if (dt < 0).any():
        k = int(np.argmax(dt < 0)) + 1
        raise BadInput(path, f"line {numbers[k]}: time going backwards ({float(t[k - 1])!r} then {float(t[k])!r})")


def _check_positions(path: Path, p: FloatArray, numbers: list[int]) -> None:
    far = ~(np.abs(p) <= MAX_ABS_POSITION_M).all(axis=1)
    if far.any():
        k = int(np.argmax(far))
        raise BadInput(path, f"line {numbers[k]}: position {p[k].tolist()} is not metres near the origin "
                             f"(|coordinate| > {MAX_ABS_POSITION_M:g} m)")


def _check_rotations(path: Path, R: FloatArray, numbers: list[int]) -> None:
    """KITTI rotation blocks: orthonormal within ROTATION_TOLERANCE, determinant > 0."""
    with np.errstate(all="ignore"):
        err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(R)
    bad = ~(err <= ROTATION_TOLERANCE)
    if bad.any():
        k = int(np.argmax(bad))
        raise BadInput(path, f"line {numbers[k]}: not a rotation matrix (largest entry of |R^T R - I| is "
                             f"{float(err[k]):.3g}, at most {ROTATION_TOLERANCE:g})")
    flipped = ~(det > 0)
    if flipped.any():
        k = int(np.argmax(flipped))
        raise BadInput(path, f"line {numbers[k]}: rotation matrix with determinant {float(det[k]):.3g} (a reflection)")


def read_tum(path: str | os.PathLike[str], name: str | None = None) -> Trajectory:
    p = Path(path)
    data, numbers = _numeric_rows(p)
    if data.shape[1] != 8:
        raise BadInput(p, f"TUM format needs 8 columns (t x y z qx qy qz qw), found {data.shape[1]}")
    _check_increasing(p, data[:, 0], numbers)
    _check_positions(p, data[:, 1:4], numbers)
    q_wxyz = data[:, [7, 4, 5, 6]]
    _check_quaternions(p, q_wxyz, numbers)
    return Trajectory(data[:, 0].copy(), data[:, 1:4].copy(), q_wxyz, name or p.name)


def read_euroc(path: str | os.PathLike[str], name: str | None = None) -> Trajectory:
    p = Path(path)
    data, numbers = _numeric_rows(p)
    if data.shape[1] < 8:
        raise BadInput(p, f"EuRoC csv needs at least 8 columns (t[ns], p, q_wxyz), found {data.shape[1]}")
    t = data[:, 0] / 1e9
    _check_increasing(p, t, numbers)
    _check_positions(p, data[:, 1:4], numbers)
    q_wxyz = data[:, 4:8].copy()
    _check_quaternions(p, q_wxyz, numbers)
    return Trajectory(t, data[:, 1:4].copy(), q_wxyz, name or p.name)


def read_kitti(path: str | os.PathLike[str], times: str | os.PathLike[str] | None = None, name: str | None = None) -> Trajectory:
    p = Path(path)
    data, numbers = _numeric_rows(p)
    if data.shape[1] != 12:
        raise BadInput(p, f"KITTI format needs 12 columns (3x4 pose rows), found {data.shape[1]}")
    T = np.zeros((len(data), 4, 4))
    T[:, :3, :] = data.reshape(-1, 3, 4)
    T[:, 3, 3] = 1.0
    _check_positions(p, T[:, :3, 3], numbers)
    _check_rotations(p, T[:, :3, :3], numbers)
    stamped = times is not None
    if times is not None:
        tp = Path(times)
        tdata, tnumbers = _numeric_rows(tp)
        if tdata.shape[1] != 1 or len(tdata) != len(data):
            raise BadInput(tp, f"times file needs one column and {len(data)} rows, has {tdata.shape[1]} x {len(tdata)}")
        t = tdata[:, 0].copy()
        _check_increasing(tp, t, tnumbers)
    else:
        t = np.arange(len(data), dtype=np.float64)
    return Trajectory.from_matrices(t, T, name or p.name, stamped=stamped)


def _check_quaternions(p: Path, q: FloatArray, numbers: list[int]) -> None:
    with np.errstate(over="ignore"):
        norm = np.linalg.norm(q, axis=1)
    bad = norm < MIN_QUATERNION_NORM
    if bad.any():
        raise BadInput(p, f"line {numbers[int(np.argmax(bad))]}: zero quaternion")
    huge = ~np.isfinite(norm)
    if huge.any():
        raise BadInput(p, f"line {numbers[int(np.argmax(huge))]}: quaternion too large (its norm overflows)")


def read_trajectory(
    path: str | os.PathLike[str],
    fmt: TrajFormat | None = None,
    times: str | os.PathLike[str] | None = None,
    name: str | None = None,
) -> Trajectory:
    """Read a trajectory file; ``fmt`` None detects the format."""
    p = Path(path)
    if not p.is_file():
        raise BadInput(p, "no such trajectory file")
    fmt = fmt or detect_format(p)
    if fmt == "tum":
        return read_tum(p, name)
    if fmt == "euroc":
        return read_euroc(p, name)
    if fmt == "kitti":
        return read_kitti(p, times, name)
    raise ValueError(f"unknown trajectory format {fmt!r}")


def write_tum(path: str | os.PathLike[str], traj: Trajectory) -> None:
    q = traj.q_W_X
    data = np.column_stack([traj.t, traj.p_W, q[:, 1:4], q[:, 0]])
    with atomic_write(path) as fh:
        fh.write("# timestamp tx ty tz qx qy qz qw\n")
        np.savetxt(fh, data, fmt="%.9f " + " ".join(["%.17g"] * 7))


def write_euroc(path: str | os.PathLike[str], traj: Trajectory) -> None:
    t_ns = np.rint(traj.t * 1e9).astype(np.int64)
    with atomic_write(path) as fh:
        fh.write("#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []\n")
        for ti, row in zip(t_ns, np.column_stack([traj.p_W, traj.q_W_X]), strict=True):
            fh.write(f"{ti}," + ",".join(f"{v:.17g}" for v in row) + "\n")


def write_kitti(path: str | os.PathLike[str], traj: Trajectory, times: str | os.PathLike[str] | None = None) -> None:
    T = traj.T_W_X[:, :3, :].reshape(-1, 12)
    with atomic_write(path) as fh:
        np.savetxt(fh, T, fmt="%.12e")
    if times is not None:
        with atomic_write(times) as fh:
            np.savetxt(fh, traj.t, fmt="%.9f")


def write_trajectory(path: str | os.PathLike[str], traj: Trajectory, fmt: TrajFormat) -> None:
    """Write ``traj`` in ``fmt`` (atomically)."""
    if fmt == "tum":
        write_tum(path, traj)
    elif fmt == "euroc":
        write_euroc(path, traj)
    elif fmt == "kitti":
        write_kitti(path, traj)
    else:
        raise ValueError(f"unknown trajectory format {fmt!r}")
