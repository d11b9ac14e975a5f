"""Kalibr calibration files: the camera chain (``camchain-imucam.yaml``) and the IMU noise (``imu.yaml``).

Camera chain: one mapping per camera ``cam0``, ``cam1``, ... with

- ``camera_model`` (only ``pinhole`` is read), ``intrinsics`` [fu, fv, pu, pv] (px),
  ``resolution`` [width, height] (px), ``distortion_model`` (``radtan``, ``equidistant`` or
  ``none``) and ``distortion_coeffs`` (four: radtan k1, k2, r1, r2; equidistant k1..k4;
  none: zeros, the key may be left out);
- ``T_cam_imu`` (4x4): the IMU frame I in the camera frame C, i.e. T_C_I (maps IMU points
  into the camera), from ``kalibr_calibrate_imu_camera``;
- ``T_cn_cnm1`` (4x4, cam1 on): camera n-1 in camera n, T_Cn_Cn-1 (maps points of the
  previous camera into this one);
- ``timeshift_cam_imu`` (s): ``t_imu = t_cam + timeshift_cam_imu``; ``rostopic``: the image topic.

IMU file: ``accelerometer_noise_density`` (m/s^2/sqrt(Hz)), ``accelerometer_random_walk``
(m/s^3/sqrt(Hz)), ``gyroscope_noise_density`` (rad/s/sqrt(Hz)), ``gyroscope_random_walk``
(rad/s^2/sqrt(Hz)), ``update_rate`` (Hz), ``rostopic``; flat (Kalibr's input file) or under
one ``imu0`` key (Kalibr's result file).

A missing key, a value that is not the numbers it must be, a transform that is not rigid, a
camera or distortion model that is not read: :class:`~mavtool.errors.BadInput` naming the
file and the key.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.io.extrinsics import parse_transform
from mavtool.io.yamlfile import load_yaml

#: distortion models read (Kalibr's names)
DISTORTION_MODELS = ("radtan", "equidistant", "none")
IMU_KEYS = ("accelerometer_noise_density", "accelerometer_random_walk", "gyroscope_noise_density",
            "gyroscope_random_walk", "update_rate")


@dataclass(frozen=True)
class KalibrCamera:
    """One camera of a chain: intrinsics (fu, fv, pu, pv) px, distortion (4,), size px, extrinsics, time shift.

    ``T_cam_imu`` = T_C_I and ``T_cn_cnm1`` = T_Cn_Cn-1 (4x4, m), None when the file has none;
    ``timeshift_cam_imu`` s (None when absent); ``rostopic`` None when absent.
    """

    name: str
    intrinsics: FloatArray
    distortion_model: str
    distortion: FloatArray
    width: int
    height: int
    T_cam_imu: FloatArray | None
    T_cn_cnm1: FloatArray | None
    timeshift_cam_imu: float | None
    rostopic: str | None


@dataclass(frozen=True)
class KalibrCamchain:
    """A camera chain file: its cameras by name (``cam0``, ``cam1``, ...)."""

    path: Path
    cameras: dict[str, KalibrCamera]


@dataclass(frozen=True)
class KalibrImu:
    """An IMU noise file: continuous-time densities (Kalibr's units), the rate (Hz) and the topic."""

    path: Path
    accelerometer_noise_density: float
    accelerometer_random_walk: float
    gyroscope_noise_density: float
    gyroscope_random_walk: float
    update_rate: float
    rostopic: str | None


def _mapping(path: Path, what: str) -> dict[str, Any]:
    doc = load_yaml(path, what)
    if not isinstance(doc, dict):
        raise BadInput(path, f"{what} must be a mapping (found {type(doc).__name__})")
    return doc


def _numbers(path: Path, doc: dict[str, Any], where: str, key: str, n: int) -> FloatArray:
    if key not in doc:
        raise BadInput(path, f"{where}: no {key!r}")
    try:
        a = np.asarray(doc[key], dtype=np.float64).ravel()
    except (TypeError, ValueError, OverflowError) as exc:
        raise BadInput(path, f"{where}.{key} is not a list of numbers") from exc
    if a.size != n or not np.all(np.isfinite(a)):
        raise BadInput(path, f"{where}.{key} must be {n} finite numbers (found {a.size})")
    return a


def _transform(path: Path, doc: dict[str, Any], where: str, key: str) -> FloatArray | None:
    if key not in doc:
        return None
    try:
        return parse_transform(doc[key], path, ())
    except BadInput as exc:
        raise BadInput(path, f"{where}.{key}: {exc.problem}") from exc


def _camera(path: Path, name: str, doc: Any) -> KalibrCamera:
    if not isinstance(doc, dict):
        raise BadInput(path, f"{name} must be a mapping")
    for key in ("camera_model", "intrinsics", "distortion_model", "resolution"):
        if key not in doc:
            raise BadInput(path, f"{name}: no {key!r}")
    if doc["camera_model"] != "pinhole":
        raise BadInput(path, f"{name}.camera_model {doc['camera_model']!r}: only pinhole cameras are read")
    model = doc["distortion_model"]
    if model not in DISTORTION_MODELS:
        raise BadInput(path, f"{name}.distortion_model {model!r} is unknown (known: {', '.join(DISTORTION_MODELS)})")
    K = _numbers(path, doc, name, "intrinsics", 4)
    if not (K[0] > 0 and K[1] > 0):
        raise BadInput(path, f"{name}.intrinsics: focal lengths must be positive (found {K[0]:g}, {K[1]:g})")
    dist = np.zeros(4) if model == "none" else _numbers(path, doc, name, "distortion_coeffs", 4)
    res = _numbers(path, doc, name, "resolution", 2)
    if not (res[0] >= 1 and res[1] >= 1 and np.all(res == np.round(res))):
        raise BadInput(path, f"{name}.resolution must be two whole numbers of pixels >= 1 (found {res.tolist()})")
    shift = None
    if "timeshift_cam_imu" in doc:
        shift = float(_numbers(path, doc, name, "timeshift_cam_imu", 1)[0])
    topic = doc.get("rostopic")
    return KalibrCamera(
        name, K, str(model), dist, int(res[0]), int(res[1]),
        _transform(path, doc, name, "T_cam_imu"), _transform(path, doc, name, "T_cn_cnm1"), shift,
        str(topic) if topic is not None else None,
    )


def read_camchain(path: str | os.PathLike[str], cameras: tuple[str, ...] = ("cam0", "cam1")) -> KalibrCamchain:
    """The cameras of the chain file ``path``; each of ``cameras`` must be in it.

    For a visual-inertial rig the first camera must have ``T_cam_imu`` and each later one
    ``T_cn_cnm1`` or ``T_cam_imu`` (BadInput otherwise).
    """
    p = Path(path)
    doc = _mapping(p, "Kalibr camchain")
    for name in cameras:
        if name not in doc:
            have = ", ".join(k for k in doc if str(k).startswith("cam")) or "none"
            raise BadInput(p, f"no {name!r} in the Kalibr camchain (cameras: {have})")
    cams = {name: _camera(p, name, doc[name]) for name in cameras}
    first = cams[cameras[0]]
    if first.T_cam_imu is None:
        raise BadInput(p, f"{first.name}: no 'T_cam_imu' (the camera-IMU extrinsics of kalibr_calibrate_imu_camera)")
    for name in cameras[1:]:
        c = cams[name]
        if c.T_cn_cnm1 is None and c.T_cam_imu is None:
            raise BadInput(p, f"{name}: no 'T_cn_cnm1' nor 'T_cam_imu' (its pose relative to the previous camera)")
    return KalibrCamchain(p, cams)


def read_imu_yaml(path: str | os.PathLike[str]) -> KalibrImu:
    """The IMU noise file ``path`` (flat, or under one ``imu0`` key); the five numbers positive and finite."""
    p = Path(path)
    doc = _mapping(p, "Kalibr imu.yaml")
    if "imu0" in doc and isinstance(doc["imu0"], dict):
        doc = doc["imu0"]
    vals = {}
    for key in IMU_KEYS:
        if key not in doc:
            raise BadInput(p, f"no {key!r} in the Kalibr imu.yaml")
        v = doc[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise BadInput(p, f"{key} = {v!r}: must be a positive finite number")
        vals[key] = float(v)
    topic = doc.get("rostopic")
    return KalibrImu(p, **vals, rostopic=str(topic) if topic is not None else None)
