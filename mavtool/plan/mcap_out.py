"""MCAP output of planning runs: MAV poses, planned paths and obstacle markers (ROS 2 messages).

Per run ``i`` (topics prefixed ``/run_{i:02d}``, frame ``world``):
- ``.../mav/pose`` geometry_msgs/PoseStamped: MAV truth at every control step,
- ``.../mpc/plan`` nav_msgs/Path: each planned trajectory (N + 1 poses, yaw from psi),
- ``.../obstacles`` visualization_msgs/MarkerArray: true obstacle ellipsoids (SPHERE markers
  with scale = 2 x semi-axes, id = obstacle id) at every control step.
Log time = message stamp = simulated time (ns from 0). Written through
:class:`mavtool.io.writer.LogWriter` (atomic at close).
"""

from __future__ import annotations

from os import PathLike
from typing import Any

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.plan.simulate import RunResult


def _yaw_quat(psi: float) -> tuple[float, float, float, float]:
    return (float(np.cos(psi / 2)), 0.0, 0.0, float(np.sin(psi / 2)))


class Msgs:
    def __init__(self) -> None:
        from mavtool.io.writer import TYPESTORE

        self.T = TYPESTORE.types

    def header(self, t_ns: int, frame: str = "world") -> Any:
        return self.T["std_msgs/msg/Header"](
            stamp=self.T["builtin_interfaces/msg/Time"](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000), frame_id=frame
        )

    def pose(self, p: FloatArray, q_wxyz: tuple[float, float, float, float]) -> Any:
        return self.T["geometry_msgs/msg/Pose"](
            position=self.T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=self.T["geometry_msgs/msg/Quaternion"](x=q_wxyz[1], y=q_wxyz[2], z=q_wxyz[3], w=q_wxyz[0]),
        )

    def pose_stamped(self, t_ns: int, p: FloatArray, psi: float) -> Any:
        return self.T["geometry_msgs/msg/PoseStamped"](header=self.header(t_ns), pose=self.pose(p, _yaw_quat(psi)))

    def path(self, t_ns: int, xs: FloatArray, dt: float) -> Any:
        poses = [self.pose_stamped(t_ns + round(k * dt * 1e9), x[:3], float(x[8])) for k, x in enumerate(xs)]
        return self.T["nav_msgs/msg/Path"](header=self.header(t_ns), poses=poses)

    def ellipsoid(self, t_ns: int, oid: int, p: FloatArray, axes: FloatArray, yaw: float) -> Any:
        T = self.T
        return T["visualization_msgs/msg/Marker"](
            header=self.header(t_ns),
            ns="obstacles",
            id=int(oid),
            type=2,  # SPHERE
            action=0,
            pose=self.pose(p, _yaw_quat(yaw)),
            scale=T["geometry_msgs/msg/Vector3"](x=2 * float(axes[0]), y=2 * float(axes[1]), z=2 * float(axes[2])),
            color=T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.8, b=0.0, a=0.6),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=200_000_000),
            frame_locked=False,
            points=[],
            colors=[],
            texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](header=self.header(t_ns), format="", data=np.zeros(0, dtype=np.uint8)),
            uv_coordinates=[],
            text="",
            mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, dtype=np.uint8)),
            mesh_use_embedded_materials=False,
        )


def write_runs_mcap(path: str | PathLike[str], runs: list[RunResult], dt: float) -> None:
    """Write the runs (with their plan records) to one MCAP file."""
    from mavtool.io.writer import LogWriter

    m = Msgs()
    with LogWriter(path, "mcap") as w:
        for i, run in enumerate(runs):
            pre = f"/run_{i:02d}"
            w.add_topic(f"{pre}/mav/pose", "geometry_msgs/msg/PoseStamped")
            w.add_topic(f"{pre}/mpc/plan", "nav_msgs/msg/Path")
            w.add_topic(f"{pre}/obstacles", "visualization_msgs/msg/MarkerArray")
            axes = [o.semi_axes for o in run.scenario.obstacles]
            yaws = [o.yaw for o in run.scenario.obstacles]
            for rec in run.plans:
                t_ns = round(rec.t * 1e9)
                k = int(np.searchsorted(run.t, rec.t - 1e-9))
                w.write(f"{pre}/mav/pose", t_ns, m.pose_stamped(t_ns, run.p[k], float(rec.xs[0, 8])))
                w.write(f"{pre}/mpc/plan", t_ns, m.path(t_ns, rec.xs, dt))
                markers = [m.ellipsoid(t_ns, o.obstacle_id, run.obstacle_p[j, k], axes[j], yaws[j]) for j, o in enumerate(run.scenario.obstacles)]
                w.write(f"{pre}/obstacles", t_ns, m.T["visualization_msgs/msg/MarkerArray"](markers=markers))
