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

import numpy as np

from mavtool.plan.simulate import RunResult


def write_runs_mcap(path: str | PathLike[str], runs: list[RunResult], dt: float) -> None:
    """Write the runs (with their plan records) to one MCAP file."""
    from mavtool.io import rosmsg as rm
    from mavtool.io.writer import LogWriter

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
                w.write(f"{pre}/mav/pose", t_ns, rm.pose_stamped(t_ns, rm.WORLD, run.p[k], float(rec.xs[0, 8])))
                w.write(f"{pre}/mpc/plan", t_ns, rm.yaw_path(t_ns, rec.xs[:, :3], rec.xs[:, 8], dt))
                markers = [rm.ellipsoid_marker(t_ns, o.obstacle_id, run.obstacle_p[j, k], axes[j], yaws[j])
                           for j, o in enumerate(run.scenario.obstacles)]
                w.write(f"{pre}/obstacles", t_ns, rm.marker_array(markers))
