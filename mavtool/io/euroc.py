"""EuRoC ASL dataset folders: ``mav0/cam0``, ``cam1``, ``imu0`` (and the ground truth) with their sensor.yaml.

Layout (Burri et al., "The EuRoC micro aerial vehicle datasets", IJRR 2016)::

    FOLDER/mav0/cam0/data.csv            #timestamp [ns],filename
    FOLDER/mav0/cam0/data/<stamp>.png
    FOLDER/mav0/cam0/sensor.yaml         T_BS, rate_hz, resolution, intrinsics, distortion_*
    FOLDER/mav0/imu0/data.csv            t [ns], w_RS_S (rad/s), a_RS_S (m/s^2)
    FOLDER/mav0/imu0/sensor.yaml         T_BS, rate_hz, noise densities and random walks
    FOLDER/mav0/state_groundtruth_estimate0/data.csv  (or gt0/) t, p_RS_R, q_RS (w x y z), v_RS_R, b_w, b_a

``T_BS`` is the sensor S in the body frame B (4x4, maps points from S to B). Stamps stay int64
nanoseconds. Everything a later step needs is checked here: a missing file or key, a value
that is not a number, stamps that do not increase, NaN samples and images missing from the
folder are :class:`~mavtool.errors.BadInput` naming the file (and the row).
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.io.extrinsics import check_rigid

#: distortion models of EuRoC / Kalibr sensor files this reader passes on
DISTORTION_MODELS = ("radial-tangential", "equidistant", "none")


@dataclass(frozen=True)
class EurocCamera:
    """One camera of the folder: intrinsics (fx, fy, cx, cy) px, distortion, T_B_S, image list."""

    name: str
    T_B_S: FloatArray
    rate_hz: float
    width: int
    height: int
    intrinsics: FloatArray
    distortion_model: str
    distortion: FloatArray
    t_ns: np.ndarray
    files: tuple[Path, ...]


@dataclass(frozen=True)
class EurocImu:
    """The IMU: samples (t int64 ns, gyro rad/s, accel m/s^2 in the sensor frame), T_B_S, noise."""

    T_B_S: FloatArray
    rate_hz: float
    t_ns: np.ndarray
    gyro: FloatArray
    accel: FloatArray
    noise: dict[str, float]


@dataclass(frozen=True)
class EurocTruth:
    """Ground truth of the body in the world R: t ns, p_R (m), q_R_B (w x y z), v_R, gyro and accel bias."""

    t_ns: np.ndarray
    p: FloatArray
    q_wxyz: FloatArray
    v: FloatArray | None
    b_g: FloatArray | None
    b_a: FloatArray | None


@dataclass(frozen=True)
class EurocFolder:
    """A EuRoC ASL folder: its cameras by name, the IMU and the ground truth (None when absent)."""

    path: Path
    cameras: dict[str, EurocCamera]
    imu: EurocImu
    truth: EurocTruth | None

    def stereo_pairs(self, left: str = "cam0", right: str = "cam1") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stamps (ns) seen by both cameras, with the index of each in ``left`` and ``right``."""
        a, b = self.cameras[left], self.cameras[right]
        common, ia, ib = np.intersect1d(a.t_ns, b.t_ns, assume_unique=True, return_indices=True)
        return common, ia, ib


def is_euroc_folder(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is (or holds ``mav0`` of) a EuRoC ASL folder."""
    p = Path(path)
    return p.is_dir() and ((p / "mav0" / "imu0").is_dir() or (p / "imu0").is_dir())


def read_euroc(path: str | os.PathLike[str], cameras: tuple[str, ...] = ("cam0", "cam1")) -> EurocFolder:
    """Read the folder ``path`` (the one holding ``mav0``, or ``mav0`` itself)."""
    root = Path(path)
    mav0 = root / "mav0" if (root / "mav0").is_dir() else root
    if not (mav0 / "imu0").is_dir():
        raise BadInput(root, "not a EuRoC ASL folder (no mav0/imu0)")
    cams = {name: _camera(mav0 / name, name) for name in cameras if (mav0 / name).is_dir()}
    truth_dir = next((mav0 / d for d in ("state_groundtruth_estimate0", "gt0") if (mav0 / d / "data.csv").is_file()), None)
    return EurocFolder(root, cams, _imu(mav0 / "imu0"), _truth(truth_dir / "data.csv") if truth_dir else None)


def _sensor_yaml(folder: Path) -> dict[str, Any]:
    from mavtool.io.yamlfile import load_yaml

    f = folder / "sensor.yaml"
    if not f.is_file():
        raise BadInput(f, "no such file (every EuRoC sensor folder has one)")
    doc = load_yaml(f, "EuRoC sensor.yaml")
    if not isinstance(doc, dict):
        raise BadInput(f, "sensor.yaml must be a mapping")
    return doc


def _numbers(f: Path, doc: dict[str, Any], key: str, n: int | None = None) -> FloatArray:
    if key not in doc:
        raise BadInput(f, f"no {key!r}")
    try:
        a = np.asarray(doc[key], dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        raise BadInput(f, f"{key} is not a list of numbers") from exc
    if (n is not None and a.size != n) or not np.all(np.isfinite(a)):
        raise BadInput(f, f"{key} must be {n} finite numbers" if n else f"{key} must be finite numbers")
    return a


def _T_BS(f: Path, doc: dict[str, Any]) -> FloatArray:
    t = doc.get("T_BS")
    data = t.get("data") if isinstance(t, dict) else None
    # EuRoC writes its transforms to 12 digits: the tighter tolerance its reader always had
    return check_rigid(_numbers(f, {"T_BS.data": data}, "T_BS.data", 16).reshape(4, 4), f, "T_BS", atol=1e-5)


def _csv(f: Path, cols: int, what: str) -> np.ndarray:
    """Rows of a numeric csv with a '#' header: (n, cols) float64 and the int64 stamps column."""
    if not f.is_file():
        raise BadInput(f, "no such file")
    try:
        with warnings.catch_warnings():  # an empty file is reported below, not warned about
            warnings.simplefilter("ignore", UserWarning)
            a = np.loadtxt(f, delimiter=",", comments="#", dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise BadInput(f, f"{what}: not a csv of numbers ({str(exc).splitlines()[0][:120]})") from exc
    if a.shape[0] == 0:
        raise BadInput(f, f"{what}: no rows")
    if a.shape[1] < cols:
        raise BadInput(f, f"{what}: {a.shape[1]} columns, {cols} needed")
    bad = ~np.isfinite(a[:, :cols]).all(axis=1)
    if bad.any():
        raise BadInput(f, f"{what}: NaN or infinite value in data row {int(np.argmax(bad)) + 1}")
    return a


def _stamps(f: Path) -> np.ndarray:
    """The first column as int64 ns (read as integers: float64 loses the last digits of 19-digit stamps)."""
    try:
        t = np.loadtxt(f, delimiter=",", comments="#", usecols=0, dtype=np.int64, ndmin=1)
    except ValueError as exc:
        raise BadInput(f, f"timestamp is not an integer of ns ({str(exc).splitlines()[0][:120]})") from exc
    back = np.diff(t) <= 0
    if back.any():
        raise BadInput(f, f"timestamps do not increase at data row {int(np.argmax(back)) + 2}")
    return t


def _camera(folder: Path, name: str) -> EurocCamera:
    f = folder / "sensor.yaml"
    doc = _sensor_yaml(folder)
    res = _numbers(f, doc, "resolution", 2)
    model = str(doc.get("distortion_model", "none"))
    if model not in DISTORTION_MODELS:
        raise BadInput(f, f"distortion_model {model!r} is not one of {', '.join(DISTORTION_MODELS)}")
    if doc.get("camera_model", "pinhole") != "pinhole":
        raise BadInput(f, f"camera_model {doc.get('camera_model')!r}: only pinhole cameras are read")
    dist = _numbers(f, doc, "distortion_coefficients") if model != "none" else np.zeros(0)
    csv = folder / "data.csv"
    if not csv.is_file():
        raise BadInput(csv, "no such file")
    try:
        with warnings.catch_warnings():  # numpy's note on the header line it skipped
            warnings.simplefilter("ignore", UserWarning)
            names = np.loadtxt(csv, delimiter=",", comments="#", usecols=1, dtype=str, ndmin=1)
    except (ValueError, IndexError) as exc:
        raise BadInput(csv, "image list: rows of 'timestamp,filename' needed") from exc
    if names.size == 0:
        raise BadInput(csv, "image list: no rows")
    t = _stamps(csv)
    files = tuple(folder / "data" / str(n).strip() for n in names)
    missing = [p for p in files if not p.is_file()]
    if missing:
        raise BadInput(missing[0], f"image listed in {csv.name} is missing ({len(missing)} of {len(files)} missing)")
    return EurocCamera(
        name, _T_BS(f, doc), float(_numbers(f, doc, "rate_hz", 1)[0]), int(res[0]), int(res[1]),
        _numbers(f, doc, "intrinsics", 4), model, dist, t, files,
    )


def _imu(folder: Path) -> EurocImu:
    """The IMU; without its sensor.yaml (some excerpts) T_B_S is the identity (EuRoC's body frame is
    the IMU's), the rate the median sample rate and ``noise`` empty."""
    csv = folder / "data.csv"
    a = _csv(csv, 7, "IMU samples")
    t = _stamps(csv)
    if not (folder / "sensor.yaml").is_file():
        rate = 1e9 / float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        return EurocImu(np.eye(4), rate, t, a[:, 1:4], a[:, 4:7], {})
    f = folder / "sensor.yaml"
    doc = _sensor_yaml(folder)
    keys = ("gyroscope_noise_density", "gyroscope_random_walk", "accelerometer_noise_density", "accelerometer_random_walk")
    noise = {k: float(_numbers(f, doc, k, 1)[0]) for k in keys}
    return EurocImu(_T_BS(f, doc), float(_numbers(f, doc, "rate_hz", 1)[0]), t, a[:, 1:4], a[:, 4:7], noise)


def _truth(csv: Path) -> EurocTruth:
    a = _csv(csv, 8, "ground truth")
    t = _stamps(csv)
    q = a[:, 4:8]
    norm = np.linalg.norm(q, axis=1)
    if np.any(np.abs(norm - 1.0) > 1e-3):
        raise BadInput(csv, f"ground truth: quaternion not of unit norm in data row {int(np.argmax(np.abs(norm - 1) > 1e-3)) + 1}")
    full = a.shape[1] >= 17
    return EurocTruth(t, a[:, 1:4], q / norm[:, None], a[:, 8:11] if full else None, a[:, 11:14] if full else None,
                      a[:, 14:17] if full else None)
