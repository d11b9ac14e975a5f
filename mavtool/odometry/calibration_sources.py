"""Where the VIO's calibration comes from: the log (camera_info + /tf_static), the synthetic
truth, a Kalibr camchain + imu.yaml, or a EuRoC folder's sensor.yaml files.

Frames: I is the frame of the IMU messages (their ``frame_id``; for a EuRoC folder imu0's
sensor frame), C1 / C2 the optical frames of the left / right images (their ``frame_id``).
``T_I_C1`` and ``T_C1_C2`` follow :mod:`mavtool.vio.calibration` (T_A_B maps B points into A).
From the log they are chained through the /tf_static tree between those frame ids
(realsense-ros: camera_link -> camera_infra1_frame -> camera_infra1_optical_frame, ...).
Kalibr: ``T_I_C1 = T_cam_imu(cam0)^-1``, ``T_C1_C2 = T_cn_cnm1(cam1)^-1`` (else
``T_cam_imu(cam0) T_cam_imu(cam1)^-1``). EuRoC: ``T_I_C = T_B_I^-1 T_B_C`` from each T_BS.

Every failure is a :class:`~mavtool.errors.BadInput` naming the file and topic; those a
calibration file would cure carry the hint ``give {calib}``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.camera import PinholeCamera, parse_camera_info
from mavtool.errors import BadInput, ParamError
from mavtool.geometry import FloatArray, se3_inverse
from mavtool.io.euroc import EurocFolder
from mavtool.io.kalibr import KalibrCamchain, KalibrCamera, KalibrImu
from mavtool.io.log import Log
from mavtool.io.poses import read_tf_chain
from mavtool.vio.calibration import StereoCalibration
from mavtool.vio.params import ImuParams
from mavtool.vio.undistort import CameraModel

CALIB_HINT = "give {calib}"
#: Kalibr's names of the four noise densities -> the ImuParams fields
_NOISE_KEYS = {"accelerometer_noise_density": "accel_white", "accelerometer_random_walk": "accel_walk",
               "gyroscope_noise_density": "gyro_white", "gyroscope_random_walk": "gyro_walk"}
#: camera_info distortion models with (k1, k2, p1, p2[, k3...]) and with the fisheye (k1..k4) coefficients
RADTAN_MODELS = ("plumb_bob", "rational_polynomial", "radtan")
EQUIDISTANT_MODELS = ("equidistant", "fisheye")
#: last name of an image_transport topic beside its raw image topic
IMAGE_TRANSPORTS = ("compressed", "compressedDepth", "theora", "zstd")


def _camera_model(width: int, height: int, K4: FloatArray, model: str, coeffs: FloatArray, path: Any,
                  topic: str | None, what: str) -> CameraModel:
    """A checked CameraModel of size, (fx, fy, cx, cy), 'radtan' / 'equidistant' and four coefficients."""
    fx, fy, cx, cy = (float(x) for x in K4)
    if width < 1 or height < 1:
        raise BadInput(path, f"{what}: image size {width}x{height} (an uncalibrated camera?)", topic, hint=CALIB_HINT)
    if not (np.isfinite([fx, fy, cx, cy]).all() and fx > 0 and fy > 0):
        raise BadInput(path, f"{what}: unusable intrinsics fx={fx:g} fy={fy:g} cx={cx:g} cy={cy:g}", topic, hint=CALIB_HINT)
    c = tuple(float(x) for x in coeffs)
    if len(c) != 4 or not np.isfinite(c).all():
        raise BadInput(path, f"{what}: {len(c)} distortion coefficients, four finite ones needed", topic)
    dist = c if model == "radtan" else (0.0, 0.0, 0.0, 0.0)
    cam = PinholeCamera(int(width), int(height), fx, fy, cx, cy, dist)
    return CameraModel(cam, model, c)  # type: ignore[arg-type]


def imu_noise(source: Any, densities: dict[str, float]) -> ImuParams:
    """The default IMU parameters with the four densities (Kalibr's key names) replaced; BadInput naming
    ``source`` when one is not a positive number."""
    try:
        return dataclasses.replace(ImuParams(), **{_NOISE_KEYS[k]: densities[k] for k in _NOISE_KEYS})
    except ParamError as exc:
        raise BadInput(source, f"IMU noise density {exc}") from exc


# ------------------------------------------------------------------------------ from the log


def camera_info_topic(log: Log, image_topic: str) -> str:
    """The camera_info topic beside ``image_topic`` (same namespace, that of the raw topic for an
    image_transport one such as ``.../image_rect_raw/compressed``); BadInput with the calib hint when none."""
    name = image_topic.rstrip("/")
    if name.rsplit("/", 1)[-1] in IMAGE_TRANSPORTS:
        name = name.rsplit("/", 1)[0]
    ns = name.rsplit("/", 1)[0]
    beside = [t for t in log.topics_by_role("camera_info") if t.rsplit("/", 1)[0] == ns and log.topics[t].count]
    if not beside:
        have = ", ".join(log.topics_by_role("camera_info")) or "none"
        raise BadInput(log.path, f"no camera_info beside the image topic (camera_info topics: {have})", image_topic,
                       hint=CALIB_HINT)
    return beside[0]


def camera_from_info(msg: Any, path: Any, topic: str) -> CameraModel:
    """The CameraModel of a decoded sensor_msgs/CameraInfo: plumb_bob / radtan (k1, k2, p1, p2; higher
    terms must be zero) or equidistant (k1..k4); another model is BadInput."""
    model = str(getattr(msg, "distortion_model", "") or "plumb_bob")
    if model in EQUIDISTANT_MODELS:
        try:
            K = np.asarray(msg.k if hasattr(msg, "k") else msg.K, dtype=np.float64).reshape(3, 3)
            D = np.asarray(msg.d if hasattr(msg, "d") else msg.D, dtype=np.float64).ravel()
            w, h = int(msg.width), int(msg.height)
        except (AttributeError, TypeError, ValueError) as exc:
            raise BadInput(path, "camera_info has no 3x3 intrinsics (K) and distortion (D)", topic) from exc
        if D.size != 4:
            raise BadInput(path, f"equidistant camera_info with {D.size} distortion coefficients (four: k1..k4)", topic)
        return _camera_model(w, h, K[[0, 1, 0, 1], [0, 1, 2, 2]], "equidistant", D, path, topic, "camera_info")
    if model not in RADTAN_MODELS:
        raise BadInput(path, f"distortion model {model!r} is unknown (known: {', '.join(RADTAN_MODELS + EQUIDISTANT_MODELS)})",
                       topic, hint=CALIB_HINT)
    info = parse_camera_info(msg, path=path, topic=topic)
    D = np.concatenate([info.D, np.zeros(max(0, 4 - info.D.size))])
    if np.any(D[4:] != 0.0):
        raise BadInput(path, f"distortion terms beyond (k1, k2, p1, p2) are not supported ({model}: {D[4:].tolist()})",
                       topic, hint=CALIB_HINT)
    return _camera_model(info.width, info.height, info.K[[0, 1, 0, 1], [0, 1, 2, 2]], "radtan", D[:4], path, topic,
                         "camera_info")


def read_camera_info(log: Log, topic: str) -> CameraModel:
    """The CameraModel of the first message of the camera_info ``topic``."""
    from mavtool.odometry.stereo_stream import first_of

    msg = first_of(log.messages([topic]))
    if msg is None:
        raise BadInput(log.path, "camera_info topic has no messages", topic, hint=CALIB_HINT)
    return camera_from_info(msg.decode(), log.path, topic)


def static_transform(log: Log, parent: str, child: str, what: str) -> FloatArray:
    """T_parent_child (4x4) through the log's /tf_static tree; BadInput with the calib hint when the tree lacks it."""
    tf = log.topics_by_role("tf_static")
    if not tf:
        raise BadInput(log.path, f"no /tf_static topic: the extrinsics ({what}) are unknown", hint=CALIB_HINT)
    if parent == child:
        return np.eye(4)
    try:
        traj = read_tf_chain(log, tf[0], parent, child)
    except BadInput as exc:
        raise BadInput(log.path, f"missing extrinsics in /tf_static ({what}): {exc.problem}", tf[0], hint=CALIB_HINT) from exc
    return np.asarray(traj.T_W_X[-1], dtype=np.float64)


def log_calibration(log: Log, left: str, right: str, frames: dict[str, str], time_shift: float) -> StereoCalibration:
    """Calibration from the log: camera_info of both image topics and the /tf_static chains between
    ``frames`` (role -> frame_id: ``imu``, ``left``, ``right``)."""
    for role in ("imu", "left", "right"):
        if not frames.get(role):
            raise BadInput(log.path, f"the {role} messages have no frame_id: the extrinsics cannot be looked up",
                           hint=CALIB_HINT)
    cam_l = read_camera_info(log, camera_info_topic(log, left))
    cam_r = read_camera_info(log, camera_info_topic(log, right))
    T_I_C1 = static_transform(log, frames["imu"], frames["left"], "IMU -> left camera")
    T_C1_C2 = static_transform(log, frames["left"], frames["right"], "left -> right camera")
    return StereoCalibration(cam_l, cam_r, T_I_C1, T_C1_C2, time_shift, source="log")


# ------------------------------------------------------------------------------ synthetic truth


def _truth_camera(path: Any, c: dict[str, Any], name: str) -> CameraModel:
    model = {"radtan": "radtan", "plumb_bob": "radtan", "equidistant": "equidistant"}.get(str(c.get("distortion_model", "radtan")))
    if model is None:
        raise BadInput(path, f"truth metadata: cameras.{name}: unknown distortion model {c.get('distortion_model')!r}")
    K4 = np.array([c["fx"], c["fy"], c["cx"], c["cy"]], dtype=np.float64)
    return _camera_model(int(c["width"]), int(c["height"]), K4, model, np.asarray(c["distortion"], np.float64), path,
                         None, f"truth metadata cameras.{name}")


def truth_calibration(doc: dict[str, Any] | None, path: Any, time_shift: float | None) -> tuple[StereoCalibration, ImuParams]:
    """Calibration and IMU noise of a synthetic log's static truth (:mod:`mavtool.io.truth`)."""
    if doc is None:
        raise BadInput(path, "no synthetic truth (no mavtool.truth metadata record nor .truth.json sidecar) for calib='truth'",
                       hint="give {calib} as a Kalibr camchain, or leave it out to read camera_info and /tf_static")
    try:
        cams = doc["cameras"]
        left = _truth_camera(path, cams["infra1"], "infra1")
        right = _truth_camera(path, cams["infra2"], "infra2")
        T_I_C1 = np.asarray(doc["T_I_C"], dtype=np.float64)
        T_C1_C2 = np.asarray(cams["T_C1_C2"], dtype=np.float64)
        shift = float(doc["timeshift_cam_imu_s"]) if time_shift is None else time_shift
        imu = doc["imu"]
        params = imu_noise(path, {k: float(imu[k]) for k in _NOISE_KEYS})
    except (KeyError, TypeError, ValueError) as exc:
        raise BadInput(path, f"truth metadata lacks the calibration ({type(exc).__name__}: {exc})") from exc
    return StereoCalibration(left, right, T_I_C1, T_C1_C2, shift, source="truth"), params


# ------------------------------------------------------------------------------ Kalibr


def _kalibr_camera(c: KalibrCamera, path: Path) -> CameraModel:
    model = "equidistant" if c.distortion_model == "equidistant" else "radtan"
    return _camera_model(c.width, c.height, c.intrinsics, model, c.distortion, path, None, f"Kalibr {c.name}")


def kalibr_calibration(chain: KalibrCamchain, time_shift: float | None) -> StereoCalibration:
    """Calibration of a Kalibr camchain's cam0 (left) and cam1 (right)."""
    c0, c1 = chain.cameras["cam0"], chain.cameras["cam1"]
    assert c0.T_cam_imu is not None  # read_camchain checked it
    if c1.T_cn_cnm1 is not None:
        T_C1_C2 = se3_inverse(c1.T_cn_cnm1)
    else:
        assert c1.T_cam_imu is not None
        T_C1_C2 = c0.T_cam_imu @ se3_inverse(c1.T_cam_imu)
    shift = time_shift if time_shift is not None else (c0.timeshift_cam_imu or 0.0)
    return StereoCalibration(_kalibr_camera(c0, chain.path), _kalibr_camera(c1, chain.path), se3_inverse(c0.T_cam_imu),
                             T_C1_C2, shift, source="kalibr")


def kalibr_imu_params(imu: KalibrImu) -> ImuParams:
    """The default IMU parameters with the four noise densities of a Kalibr imu.yaml."""
    return imu_noise(imu.path, {k: float(getattr(imu, k)) for k in _NOISE_KEYS})


# ------------------------------------------------------------------------------ EuRoC

def euroc_mav0(path: Path) -> Path:
    """The ``mav0`` folder of a EuRoC folder given as the folder holding it or as ``mav0`` itself."""
    return path / "mav0" if (path / "mav0").is_dir() else path


_EUROC_MODELS = {"radial-tangential": "radtan", "equidistant": "equidistant", "none": "radtan"}


def euroc_calibration(folder: EurocFolder, left: str, right: str, time_shift: float | None) -> StereoCalibration:
    """Calibration of a EuRoC folder's ``left`` and ``right`` cameras from their sensor.yaml (one clock: shift 0)."""
    models = []
    for name in (left, right):
        c = folder.cameras[name]
        coeffs = c.distortion if c.distortion_model != "none" else np.zeros(4)
        where = euroc_mav0(folder.path) / name / "sensor.yaml"
        models.append(_camera_model(c.width, c.height, c.intrinsics, _EUROC_MODELS[c.distortion_model], coeffs, where,
                                    None, f"EuRoC {name}"))
    T_B_I = folder.imu.T_B_S
    T_B_C1, T_B_C2 = folder.cameras[left].T_B_S, folder.cameras[right].T_B_S
    return StereoCalibration(models[0], models[1], se3_inverse(T_B_I) @ T_B_C1, se3_inverse(T_B_C1) @ T_B_C2,
                             0.0 if time_shift is None else time_shift, source="euroc")


def euroc_imu_params(folder: EurocFolder) -> ImuParams | None:
    """The default IMU parameters with imu0's sensor.yaml noise densities; None when it has none."""
    n = folder.imu.noise
    if not n:
        return None
    return imu_noise(euroc_mav0(folder.path) / "imu0" / "sensor.yaml", n)
