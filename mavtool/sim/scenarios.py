"""The registry of scenarios (thesis experiments), each a small :class:`~mavtool.sim.scene.Scene`.

- ``vio-lab``: 60 s flight through an 8 x 6 x 3 m textured room (x in [-4, 4], y in [-3, 3],
  z in [0, 3]) on a Lissajous-like path, up to ~1.6 m/s, with a slow yaw sweep and yaw
  oscillations (thesis Ch. 4 data collection).
- ``static-obstacles``: the MAV hovers at (-2.5, 0, 1.2) m facing +x with a few cm of drift,
  two static boxes of known size at ~2.0 m and ~3.5 m (Fig. 5-6).
- ``pedestrians``: the same hover facing two walkers (boxes 0.8 x 0.8 x 1.8 m) walking back and
  forth at 1.2 m/s mean speed on perpendicular diagonal paths crossing 3.25 m ahead, a quarter
  period apart so they never collide (centres >= 1.3 m apart); seen from the MAV the near one
  passes in front of the far one about a fifth of the time (Fig. 5-8).
- ``imu-static``: IMU only, stationary and level, 4 h (Allan-variance data, App. A-1).

Add a scenario by registering a function returning a Scene in :data:`SCENARIOS`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mavtool.sim.motion import LinearWalk, MavMotion, Sinusoids, Static
from mavtool.sim.scene import Obstacle, Scene, SensorRig
from mavtool.sim.shapes import Box, Cylinder, Room

LAB_ROOM = Room(size=(8.0, 6.0, 3.0), origin=(-4.0, -3.0, 0.0))


def vio_lab() -> Scene:
    mav = MavMotion(
        x=Sinusoids(0.0, (2.6,), (0.5,), (0.0,)),
        y=Sinusoids(0.0, (1.6,), (0.6,), (0.5,)),
        z=Sinusoids(1.4, (0.35,), (0.31,), (1.0,)),
        yaw=Sinusoids(0.0, (0.9, 0.6), (0.23, 0.41), (0.0, 1.0), rate=0.08),
    )
    furniture = (
        Box((3.4, 2.5, 0.5), (0.8, 0.8, 1.0), 0.3),
        Cylinder((-3.3, -2.3, 1.5), 0.3, 3.0),
        Box((-3.4, 2.3, 0.4), (0.6, 1.2, 0.8), 0.0),
    )
    return Scene(
        "vio-lab",
        60.0,
        mav,
        room=LAB_ROOM,
        static=furniture,
        description="flight through a textured 8 x 6 x 3 m room, up to ~1.6 m/s, yaw changes (thesis Ch. 4)",
    )


def _hover() -> MavMotion:
    return MavMotion(
        x=Sinusoids(-2.5, (0.03, 0.01), (0.21, 0.67), (0.0, 0.4)),
        y=Sinusoids(0.0, (0.025, 0.01), (0.17, 0.53), (1.0, 2.0)),
        z=Sinusoids(1.2, (0.02,), (0.29,), (0.3,)),
        yaw=Sinusoids(0.0, (float(np.deg2rad(1.5)),), (0.13,), (0.0,)),
    )


def static_obstacles() -> Scene:
    obstacles = (
        Obstacle(1, "box1", (0.6, 0.6, 1.5), Static((-0.5, -0.5, 0.75), 0.0)),
        Obstacle(2, "box2", (0.5, 1.0, 1.8), Static((1.0, 0.7, 0.9), 0.2)),
    )
    return Scene(
        "static-obstacles",
        20.0,
        _hover(),
        room=LAB_ROOM,
        obstacles=obstacles,
        description="hover facing two static boxes at ~2.0 and ~3.5 m (thesis Fig. 5-6)",
    )


def pedestrians() -> Scene:
    # perpendicular diagonal paths crossing at (0.75, 0), 2.0-4.5 m in front of the MAV, walked a
    # quarter period apart: the centres stay >= 1.3 m apart, the bearings from the MAV cross.
    speed, h, xc = 1.2, 1.24, 0.75
    a = LinearWalk((xc - h, -h, 0.9), (xc + h, h, 0.9), speed, 0.0)
    quarter = 0.25 * 2.0 * float(np.hypot(2 * h, 2 * h)) / speed
    b = LinearWalk((xc - h, h, 0.9), (xc + h, -h, 0.9), speed, quarter)
    obstacles = (
        Obstacle(1, "pedestrian1", (0.8, 0.8, 1.8), a),
        Obstacle(2, "pedestrian2", (0.8, 0.8, 1.8), b),
    )
    return Scene(
        "pedestrians",
        20.0,
        _hover(),
        room=LAB_ROOM,
        obstacles=obstacles,
        description="hover facing two pedestrians walking crossing paths at ~1.2 m/s (thesis Fig. 5-8)",
    )


def imu_static() -> Scene:
    still = MavMotion(Sinusoids(0.0), Sinusoids(0.0), Sinusoids(0.3), Sinusoids(0.0), tilt_from_accel=False)
    rig = SensorRig(ir_rate_hz=None, depth_rate_hz=None, mocap=None)
    return Scene(
        "imu-static",
        4 * 3600.0,
        still,
        rig=rig,
        description="stationary IMU for Allan variance (thesis App. A-1, ~4 h)",
        truth_imu_decimation=650,
    )


SCENARIOS: dict[str, Callable[[], Scene]] = {
    "vio-lab": vio_lab,
    "static-obstacles": static_obstacles,
    "pedestrians": pedestrians,
    "imu-static": imu_static,
}


def get_scenario(name: str) -> Scene:
    """The Scene registered under ``name`` (KeyError listing the names otherwise)."""
    try:
        return SCENARIOS[name]()
    except KeyError as exc:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from exc
