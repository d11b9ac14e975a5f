"""The VIO's output over a run: one estimate per processed stereo frame, timings and events.

Frames and conventions as :mod:`mavtool.vio.state`: ``R_W_I`` / ``p_W_I`` the IMU pose in the
world W (gauge: the initial state), ``v_W`` its velocity (m/s), biases in I. Stamps are in the
IMU clock (s): an image stamped ``t`` by the camera is estimated at ``t + time_shift``.
``cov_pose`` (6, 6) is the covariance of the right-perturbation error ``(dtheta [rad, I frame],
dp [m, W frame])``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import FloatArray
from mavtool.stats import summary
from mavtool.trajectory import Trajectory
from mavtool.vio.params import VioParams


@dataclass(frozen=True)
class Reset:
    """A filter reset: at frame ``frame`` (index into the result), time ``t`` (s), and why."""

    frame: int
    t: float
    reason: str


@dataclass(frozen=True)
class VioResult:
    """Estimates at N frames and how they were obtained.

    ``t`` (N,) s; ``R_W_I`` (N, 3, 3); ``p_W_I``, ``v_W``, ``b_g`` (rad/s), ``b_a`` (m/s^2) (N, 3);
    ``cov_pose`` (N, 6, 6); ``cov_vel`` (N, 3, 3) m^2/s^2; ``front_end_ms``, ``filter_ms`` (N,) wall
    time per stereo pair, ms; ``tracked`` (N,) stereo features the front end delivered; ``used``
    (N,) features in the frame's update; ``gated`` (N,) features the chi-square gate rejected;
    ``zupt`` (N,) frames with a zero-velocity update; ``resets``; ``init`` how the filter
    started (``method``, ``t`` s, ``skipped_frames``); ``warnings``; ``params`` as run.
    """

    t: FloatArray
    R_W_I: FloatArray
    p_W_I: FloatArray
    v_W: FloatArray
    b_g: FloatArray
    b_a: FloatArray
    cov_pose: FloatArray
    cov_vel: FloatArray
    front_end_ms: FloatArray
    filter_ms: FloatArray
    tracked: NDArray[np.int64]
    used: NDArray[np.int64]
    gated: NDArray[np.int64]
    zupt: NDArray[np.bool_]
    resets: tuple[Reset, ...] = ()
    init: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    params: VioParams = field(default_factory=VioParams)

    def __len__(self) -> int:
        return int(self.t.size)

    def T_W_I(self) -> FloatArray:
        """(N, 4, 4) IMU poses."""
        T = np.broadcast_to(np.eye(4), (len(self), 4, 4)).copy()
        T[:, :3, :3] = self.R_W_I
        T[:, :3, 3] = self.p_W_I
        return T

    def trajectory(self, name: str = "vio") -> Trajectory:
        """The estimate as a :class:`~mavtool.trajectory.Trajectory` of the IMU frame."""
        return Trajectory.from_matrices(self.t, self.T_W_I(), name=name)

    def runtime_ms(self) -> dict[str, float | None]:
        """Per stereo pair: median and p95 of the total, the medians (and p95) of front end and filter."""
        total = self.front_end_ms + self.filter_ms
        out = summary(total, ("median", "p95"), empty=None)
        fe = summary(self.front_end_ms, ("median", "p95"), empty=None)
        fi = summary(self.filter_ms, ("median", "p95"), empty=None)
        out.update({"front_end_median": fe["median"], "front_end_p95": fe["p95"],
                    "filter_median": fi["median"], "filter_p95": fi["p95"]})
        return out

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` document of ``mavtool vio`` (without the command's own keys)."""
        tracked = summary(self.tracked, ("median", "mean"), empty=None)
        return {
            "frames": len(self),
            "resets": [dataclasses.asdict(r) for r in self.resets],
            "runtime_ms": self.runtime_ms(),
            "features": {
                "tracked_median": tracked["median"],
                "tracked_mean": tracked["mean"],
                "tracked_min": int(self.tracked.min()) if len(self) else None,
                "used_median": summary(self.used, ("median",), empty=None)["median"],
                "gated_total": int(self.gated.sum()),
                "used_total": int(self.used.sum()),
            },
            "zupt_frames": int(self.zupt.sum()),
            "init": dict(self.init),
            "warnings": list(self.warnings),
            "params": dataclasses.asdict(self.params),
        }
