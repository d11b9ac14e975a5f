"""PNG plots of a VIO run (``mavtool vio --plot DIR``): the trajectory from above, the pose
uncertainty over time, the features per frame and the runtime per stereo pair. matplotlib
(Agg) is imported inside the function; each file is written atomically.

Frames as :mod:`mavtool.odometry.outputs`: positions in W (m); the orientation std is of the
world-frame angle dtheta_W (about W's x, y, z; z is yaw), from ``cov_pose``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.io.output import atomic_path, make_dirs
from mavtool.odometry.outputs import pose_covariance_ros
from mavtool.vio.result import VioResult

#: the files :func:`plot_run` writes into its folder
PLOT_NAMES: tuple[str, ...] = ("trajectory.png", "uncertainty.png", "features.png", "runtime.png")


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt: Any, fig: Any, path: Path) -> Path:
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def pose_std(result: VioResult) -> tuple[FloatArray, FloatArray]:
    """Per frame: position std (N, 3) m along W's axes and orientation std (N, 3) deg about them."""
    cov = pose_covariance_ros(result.R_W_I, result.cov_pose)
    var = np.clip(np.diagonal(cov, axis1=-2, axis2=-1), 0.0, None)
    return np.sqrt(var[:, :3]), np.degrees(np.sqrt(var[:, 3:]))


def frame_period(t: FloatArray) -> float | None:
    """The median time between frames, s (None with fewer than two frames)."""
    return float(np.median(np.diff(t))) if len(t) > 1 else None


def plot_run(result: VioResult, out_dir: str | os.PathLike[str], gt_in_W: FloatArray | None = None,
             gt_label: str = "ground truth") -> list[Path]:
    """Write the files of :data:`PLOT_NAMES` into ``out_dir``; return their paths.

    ``gt_in_W`` (M, 3): ground-truth positions mapped into the estimate's world W (the inverse
    of the evaluation's alignment), drawn in the top view when given.
    """
    plt = _plt()
    out = make_dirs(out_dir)
    t = result.t - (result.t[0] if len(result) else 0.0)
    written: list[Path] = []

    fig, ax = plt.subplots(figsize=(7, 6))
    if gt_in_W is not None and len(gt_in_W):
        ax.plot(gt_in_W[:, 0], gt_in_W[:, 1], color="0.3", ls="--", lw=1.5, label=f"{gt_label} (aligned)")
    ax.plot(result.p_W_I[:, 0], result.p_W_I[:, 1], color="tab:blue", lw=1.2, label="VIO estimate")
    if len(result):
        ax.plot(result.p_W_I[0, 0], result.p_W_I[0, 1], "o", color="tab:green", label="start")
    for r in result.resets:
        ax.plot(result.p_W_I[r.frame, 0], result.p_W_I[r.frame, 1], "x", color="tab:red", ms=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"trajectory of the IMU, top view ({len(result)} frames, {len(result.resets)} resets)")
    written.append(_save(plt, fig, out / PLOT_NAMES[0]))

    pos, rot = pose_std(result)
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for i, axis in enumerate("xyz"):
        axes[0].plot(t, pos[:, i], lw=1.0, label=axis)
        axes[1].plot(t, rot[:, i], lw=1.0, label=f"about {axis}" + (" (yaw)" if axis == "z" else ""))
    axes[0].set_ylabel("position std [m]")
    axes[1].set_ylabel("orientation std [deg]")
    axes[1].set_xlabel("time since the first frame [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("pose uncertainty (1 sigma, world axes)")
    written.append(_save(plt, fig, out / PLOT_NAMES[1]))

    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot(t, result.tracked, lw=1.0, label="tracked (stereo)")
    ax.plot(t, result.used, lw=1.0, label="used in the update")
    ax.plot(t, result.gated, lw=1.0, label="rejected by the gate")
    ax.set_xlabel("time since the first frame [s]")
    ax.set_ylabel("features")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("features per frame")
    written.append(_save(plt, fig, out / PLOT_NAMES[2]))

    fig, ax = plt.subplots(figsize=(10, 4))
    ax.stackplot(t, result.front_end_ms, result.filter_ms, labels=["front end", "filter"], alpha=0.8)
    period = frame_period(result.t)
    if period is not None:
        ax.axhline(period * 1e3, color="tab:red", ls="--", lw=1.0, label=f"frame period {period * 1e3:.1f} ms")
    ax.set_xlabel("time since the first frame [s]")
    ax.set_ylabel("wall time per stereo pair [ms]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("runtime per stereo pair")
    written.append(_save(plt, fig, out / PLOT_NAMES[3]))
    return written


def gt_in_estimate_frame(gt_p_W: FloatArray, R: FloatArray, t: FloatArray, s: float) -> FloatArray:
    """Ground-truth positions (M, 3) mapped into the estimate's frame by the inverse of the
    alignment ``p_gt = s R p_est + t``: ``p_est = R^T (p_gt - t) / s``."""
    return ((np.asarray(gt_p_W) - t) @ R) / s
