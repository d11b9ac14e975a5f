"""Scene descriptions: room, obstacles with motion, the MAV trajectory and the sensor rig.

A :class:`Scene` is plain data (frozen dataclasses); :meth:`Scene.primitives_at` turns it
into the renderer's world-frame primitives (:mod:`mavtool.sim.shapes`) at one instant, so
the log generator and a closed-loop simulator share one description.

Sensor rig (:class:`SensorRig`), frames: W world (z up), I = B the IMU / body frame (FLU),
C the left infrared camera (optical), C2 the right one, M the mocap marker frame.
T_C_I is Table A-2's left-camera extrinsic (the rounded rotation printed there,
re-orthonormalised; translation in mm converted to m): p_C = R_C_I p_I + t_C.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from mavtool.errors import ParamError
from mavtool.params import Params, load_yaml, params_from_document
from mavtool.sim.depth_sensor import DepthNoise
from mavtool.sim.imu_model import ImuNoise, ImuParams
from mavtool.sim.mocap_model import MocapParams
from mavtool.sim.motion import MavMotion, ObstacleMotion
from mavtool.sim.shapes import Box, Cylinder, Ellipsoid, Primitive, Room

FloatArray = NDArray[np.float64]

_R_C_I_TABLE = np.array([[-0.0029, -0.9999, 0.0064], [-0.0033, -0.0064, -0.9999], [0.9999, -0.0029, -0.0033]])
_T_C_I_MM = np.array([-3.52426, -4.67344, -6.04857])


def _orthonormalise(R: FloatArray) -> FloatArray:
    U, _, Vt = np.linalg.svd(R)
    out: FloatArray = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return out


def table_a2_T_C_I() -> FloatArray:
    """T_C_I (4x4): pose of the IMU in the left infrared camera frame (Table A-2, Kalibr T_cam_imu)."""
    T = np.eye(4)
    T[:3, :3] = _orthonormalise(_R_C_I_TABLE)
    T[:3, 3] = _T_C_I_MM * 1e-3
    return T


@dataclass(frozen=True)
class SensorRig(Params):
    """Rates and models of the D435i + mocap rig. Rates in Hz, within the D435i's 90 Hz at
    424 x 240; ``None`` switches a stream off."""

    LIMITS: ClassVar[Mapping[str, str]] = {"ir_rate_hz": "(0, 90]", "depth_rate_hz": "(0, 90]", "exposure_noise_std": ">= 0"}

    ir_rate_hz: float | None = 15.0
    depth_rate_hz: float | None = 60.0
    imu: ImuParams = field(default_factory=ImuParams)
    mocap: MocapParams | None = field(default_factory=MocapParams)
    imu_mode: Literal["separate", "united"] = "separate"
    exposure_noise_std: float = 2.0
    """Infrared exposure noise std (grey levels)."""

    @property
    def T_C_I(self) -> FloatArray:
        return table_a2_T_C_I()

    @property
    def T_I_C(self) -> FloatArray:
        T = self.T_C_I
        out = np.eye(4)
        out[:3, :3] = T[:3, :3].T
        out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
        return out


@dataclass(frozen=True)
class Obstacle:
    """A moving or static obstacle: its rigid-body name, shape and motion of its centre.

    ``shape``: 'box' (size = (l, w, h) m), 'cylinder' (size = (2r, 2r, h)) or 'ellipsoid'
    (size = full axes (2a, 2b, 2c)). The truth marker is always the bounding box of that size.
    """

    obstacle_id: int
    name: str
    size: tuple[float, float, float]
    motion: ObstacleMotion
    shape: Literal["box", "cylinder", "ellipsoid"] = "box"

    def primitive(self, center: FloatArray, yaw: float) -> Primitive:
        c = (float(center[0]), float(center[1]), float(center[2]))
        sx, sy, sz = self.size
        if self.shape == "box":
            return Box(c, self.size, float(yaw), self.obstacle_id)
        if self.shape == "cylinder":
            return Cylinder(c, 0.5 * sx, sz, self.obstacle_id)
        return Ellipsoid(c, (0.5 * sx, 0.5 * sy, 0.5 * sz), float(yaw), self.obstacle_id)

    def to_dict(self) -> dict[str, object]:
        return {
            "id": self.obstacle_id,
            "name": self.name,
            "shape": self.shape,
            "size_m": self.size,
            "motion": self.motion.to_dict(),
        }


@dataclass(frozen=True)
class Scene:
    """A scenario: world geometry, obstacles, the MAV motion, the rig and the default duration (s)."""

    name: str
    duration_s: float
    mav: MavMotion
    room: Room | None = None
    static: tuple[Primitive, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    rig: SensorRig = field(default_factory=SensorRig)
    description: str = ""
    truth_imu_decimation: int = 1
    """Write /truth/imu_state and /truth/imu_bias every n-th IMU stamp (1 = every stamp)."""

    def __post_init__(self) -> None:
        # a description, not a parameter set: only the two numbers the generator divides by
        d = self.duration_s
        if isinstance(d, bool) or not isinstance(d, int | float) or not (math.isfinite(d) and d > 0):
            raise ParamError("duration_s", d, "must be a finite number > 0")
        n = self.truth_imu_decimation
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ParamError("truth_imu_decimation", n, "must be a whole number >= 1")

    def with_(self, **changes: object) -> Scene:
        return replace(self, **changes)  # type: ignore[arg-type]

    def obstacle_states(self, t: float) -> list[tuple[Obstacle, FloatArray, float]]:
        """(obstacle, centre (3,) m in W, yaw rad) at true time t (s)."""
        out = []
        for ob in self.obstacles:
            c, _, yaw = ob.motion.centre_yaw(np.array([t]))
            out.append((ob, c[0], float(yaw[0])))
        return out

    def primitives_at(self, t: float) -> list[Primitive]:
        """World-frame primitives at true time t (s): room, static geometry, obstacles."""
        prims: list[Primitive] = []
        if self.room is not None:
            prims.append(self.room)
        prims.extend(self.static)
        prims.extend(ob.primitive(c, yaw) for ob, c, yaw in self.obstacle_states(t))
        return prims

    def to_dict(self) -> dict[str, object]:
        def prim(p: Primitive) -> dict[str, object]:
            d: dict[str, object] = {"type": type(p).__name__}
            d.update(vars(p))
            return d

        return {
            "name": self.name,
            "description": self.description,
            "duration_s": self.duration_s,
            "room": None if self.room is None else prim(self.room),
            "static": [prim(p) for p in self.static],
            "obstacles": [ob.to_dict() for ob in self.obstacles],
            "mav_motion": self.mav.to_dict(),
            "rates_hz": {
                "infrared": self.rig.ir_rate_hz,
                "depth": self.rig.depth_rate_hz,
                "mocap": None if self.rig.mocap is None else self.rig.mocap.rate_hz,
            },
            "imu_mode": self.rig.imu_mode,
            "truth_imu_decimation": self.truth_imu_decimation,
        }


def box(center: tuple[float, float, float], size: tuple[float, float, float], yaw: float = 0.0) -> Box:
    """A static box (no obstacle id)."""
    return Box(center, size, yaw, None)


__all__ = [
    "Box",
    "Cylinder",
    "Ellipsoid",
    "Obstacle",
    "Room",
    "Scene",
    "SensorRig",
    "box",
    "rig_with_overrides",
    "table_a2_T_C_I",
]


#: sections of a rig configuration (``mavtool synth --config``)
RIG_SECTIONS = ("imu", "accel_clock", "gyro_clock", "mocap", "camera", "depth_noise")
_CAMERA_KEYS = ("ir_rate_hz", "depth_rate_hz", "exposure_noise_std")


def _section(doc: Mapping[str, Any], name: str, source: str | None) -> dict[str, Any] | None:
    sec = doc.get(name)
    if sec is None:
        return None
    if not isinstance(sec, Mapping):
        raise ParamError(name, sec, "must be a mapping of parameters", source)
    return dict(sec)


def _merged(cls: type[Any], current: Any, sec: dict[str, Any], name: str, source: str | None) -> Any:
    """``current`` (a parameter dataclass) with the keys of the section ``sec`` replaced."""
    return params_from_document(cls, {**{f.name: getattr(current, f.name) for f in fields(current)}, **sec}, source or "", name)


def _only(sec: dict[str, Any], known: tuple[str, ...], name: str, source: str | None) -> None:
    for k in sec:
        if k not in known:
            raise ParamError(f"{name}.{k}", sec[k], f"not a parameter of the {name} section (known: {', '.join(known)})", source)


def rig_with_overrides(rig: SensorRig, m: Mapping[str, Any], source: str | None = None) -> SensorRig:
    """A rig with parameters replaced from a mapping (a YAML document), e.g.::

        imu: {accel_white: 1.317e-3, gyro_walk: 3.013e-6, time_shift_cam_imu_s: 0.0068}
        accel_clock: {rate_hz: 250, jitter_s: 2.0e-5}
        gyro_clock: {rate_hz: 400}
        mocap: {rate_hz: 150, position_noise_m: 3.0e-4}
        camera: {ir_rate_hz: 15, depth_rate_hz: 60, exposure_noise_std: 2.0}

    ``imu`` takes the :class:`ImuNoise` fields and ``time_shift_cam_imu_s``; the other keys of a
    section keep the rig's values. A ``mocap`` section is checked also when the rig has no mocap
    (it then stays off). Unknown sections or keys and bad values raise
    :class:`~mavtool.errors.ParamError` naming the dotted key and ``source`` (the file).
    (Depth noise: :meth:`mavtool.sim.depth_sensor.DepthNoise.from_mapping`.)
    """
    if not isinstance(m, Mapping):
        raise ParamError("config", m, f"must be a mapping of sections ({', '.join(RIG_SECTIONS)})", source)
    for k in m:
        if k not in RIG_SECTIONS:
            raise ParamError(str(k), m[k], f"not a section of the rig configuration (known: {', '.join(RIG_SECTIONS)})", source)
    imu = rig.imu
    sec = _section(m, "imu", source)
    if sec is not None:
        noise_keys = tuple(f.name for f in fields(ImuNoise))
        _only(sec, (*noise_keys, "time_shift_cam_imu_s"), "imu", source)
        shift = sec.pop("time_shift_cam_imu_s", imu.time_shift_cam_imu_s)
        noise = _merged(ImuNoise, imu.noise, sec, "imu", source)
        try:
            imu = replace(imu, noise=noise, time_shift_cam_imu_s=shift)
        except ParamError as exc:
            raise exc.within("imu", source) from exc
    for name in ("accel_clock", "gyro_clock"):
        sec = _section(m, name, source)
        if sec is not None:
            imu = replace(imu, **{name: _merged(type(getattr(imu, name)), getattr(imu, name), sec, name, source)})
    out = replace(rig, imu=imu)
    sec = _section(m, "mocap", source)
    if sec is not None:
        mocap = _merged(MocapParams, out.mocap if out.mocap is not None else MocapParams(), sec, "mocap", source)
        if out.mocap is not None:
            out = replace(out, mocap=mocap)
    sec = _section(m, "camera", source)
    if sec is not None:
        _only(sec, _CAMERA_KEYS, "camera", source)
        try:
            out = replace(out, **sec)
        except ParamError as exc:
            raise exc.within("camera", source) from exc
    return out


def scene_with_config(scene: Scene, path: str | os.PathLike[str]) -> tuple[Scene, DepthNoise]:
    """The scene with its rig parameters from the YAML file ``path`` (sections of
    :func:`rig_with_overrides` and ``depth_noise``), and the depth noise model.

    BadInput (exit 3) for a file that cannot be read or parsed; ParamError (exit 2) naming the
    file and the dotted key (``gyro_clock.rate_hz``) for an unknown section or key or a bad value.
    """
    doc = load_yaml(path)
    doc = {} if doc is None else doc
    rig = rig_with_overrides(scene.rig, doc, str(path))
    depth = params_from_document(DepthNoise, doc.get("depth_noise"), path, "depth_noise")
    return scene.with_(rig=rig), depth
