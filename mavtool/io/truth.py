"""The ground truth of mavtool's synthetic logs: its topics, its metadata record and its sidecar file.

Truth topics (standard messages, so Foxglove and RViz display them):

- ``/truth/camera_pose`` geometry_msgs/PoseStamped, frame ``world``: T_W_C of the left
  infrared camera at the true exposure time of every image (infrared and depth); the
  header stamp is the image's stamp (true time minus the camera-IMU time shift).
- ``/truth/imu_state`` nav_msgs/Odometry, frame ``world``, child ``camera_imu_frame``:
  pose = T_W_I; ``twist.linear`` = velocity of I in **W** (m/s, world frame, unlike the
  ROS convention of the child frame); ``twist.angular`` = angular velocity of I in **I**
  (rad/s, what a noise-free gyro reads). Covariances are zero. Stamped at every IMU stamp
  (union of accelerometer and gyroscope stamps; scenes may decimate it, see
  ``Scene.truth_imu_decimation``: ``imu-static`` writes it at ~1 Hz).
- ``/truth/imu_bias`` geometry_msgs/AccelStamped, frame ``camera_imu_frame``:
  ``accel.linear`` = accelerometer bias (m/s^2), ``accel.angular`` = gyroscope bias
  (rad/s), at the same stamps as ``/truth/imu_state``.
- ``/truth/obstacles`` visualization_msgs/MarkerArray of CUBE markers (ns ``obstacles``,
  id = obstacle id, frame ``world``): box centre, yaw (orientation) and size (scale) at
  every depth stamp, stamped with the depth image's stamp (true time of the exposure).

Static truth (intrinsics, extrinsics, time shift, noise parameters, scene, seed, version:
what each generator knows) is one JSON document: the metadata record ``mavtool.truth``
(key ``json``; MCAP metadata, the ROS 2 bag's ``custom_data``) and, for every format, the
sidecar file ``<log>.truth.json``. Matrices in it are lists of rows (:func:`matrix_list`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

CAMERA_POSE = "/truth/camera_pose"
IMU_STATE = "/truth/imu_state"
IMU_BIAS = "/truth/imu_bias"
OBSTACLES = "/truth/obstacles"

#: what each truth topic holds (written into the static truth's conventions)
TOPICS: dict[str, str] = {
    CAMERA_POSE: "PoseStamped T_W_C at every image stamp",
    IMU_STATE: "Odometry: pose T_W_I, twist.linear v in W, twist.angular omega in I",
    IMU_BIAS: "AccelStamped: accel.linear accel bias (m/s^2), accel.angular gyro bias (rad/s)",
    OBSTACLES: "MarkerArray of CUBE markers (id, centre, yaw, size) at every depth stamp",
}

#: name of the metadata record holding the static truth, and its key
METADATA_NAME = "mavtool.truth"
METADATA_KEY = "json"
#: the sidecar file of a log is the log's path with this suffix
SIDECAR_SUFFIX = ".truth.json"


class _MetadataWriter(Protocol):
    def add_metadata(self, name: str, data: dict[str, str]) -> None: ...


class _MetadataLog(Protocol):
    def metadata(self) -> dict[str, dict[str, str]]: ...


def sidecar_path(log_path: str | os.PathLike[str]) -> Path:
    """``<log_path>.truth.json``."""
    return Path(str(log_path) + SIDECAR_SUFFIX)


def matrix_list(T_A_B: NDArray[np.float64]) -> list[list[float]]:
    """A matrix as a list of rows of floats (the static truth's form)."""
    return [[float(x) for x in row] for row in np.asarray(T_A_B)]


def json_ready(doc: Any) -> Any:
    """The static truth with numpy values turned into JSON types (as written to the sidecar)."""
    from mavtool.io.output import to_jsonable

    return to_jsonable(doc)


def write_metadata(writer: _MetadataWriter, doc: Any) -> None:
    """Put the static truth ``doc`` into the log's ``mavtool.truth`` record (JSON, sorted keys)."""
    writer.add_metadata(METADATA_NAME, {METADATA_KEY: json.dumps(json_ready(doc), sort_keys=True)})


def write_sidecar(log_path: str | os.PathLike[str], doc: Any) -> Path:
    """Write the static truth ``doc`` to ``<log_path>.truth.json`` (atomically); return that path."""
    from mavtool.io.output import write_json

    path = sidecar_path(log_path)
    write_json(path, doc)
    return path


def read_truth(log: _MetadataLog, log_path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The static truth of an open log: its ``mavtool.truth`` record, else the sidecar file;
    None when there is neither (or neither parses as JSON)."""
    meta = log.metadata().get(METADATA_NAME)
    if meta and METADATA_KEY in meta:
        try:
            data: dict[str, Any] = json.loads(meta[METADATA_KEY])
            return data
        except json.JSONDecodeError:
            pass
    side = sidecar_path(log_path)
    if side.is_file():
        try:
            data = json.loads(side.read_text())
            return data
        except (OSError, json.JSONDecodeError):
            return None
    return None
