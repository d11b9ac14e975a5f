"""PNG plots of a detection run: facade comparison (Fig. 5-7), top view with velocity
arrows (Fig. 5-9), runtime box plot. matplotlib is imported inside the functions (Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mavtool.io.output import atomic_path
from mavtool.perception.facade_errors import FACADES
from mavtool.perception.run import DetectionRun


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_facades(run: DetectionRun, out: Path) -> list[Path]:
    """One figure per true obstacle: the six facades over time, detected vs true (m)."""
    plt = _plt()
    written: list[Path] = []
    fe = run.facades
    if fe is None:
        return written
    t0 = run.frames[0].t if run.frames else 0.0
    for oid in sorted(fe.t):
        t, est, tru = fe.arrays(oid)
        fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
        for i, (ax, name) in enumerate(zip(axes.ravel(), FACADES, strict=True)):
            ax.plot(t - t0, est[:, i], ".", ms=2, color="tab:blue", label="detected")
            ax.plot(t - t0, tru[:, i], "-", color="tab:red", label="true")
            err = est[:, i] - tru[:, i]
            ax.set_title(f"{name}: mean {err.mean():+.3f} m, std {err.std():.3f} m", fontsize=9)
            ax.set_ylabel("m (heading frame)")
            ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("time (s)")
        fig.suptitle(f"obstacle {oid}: detected vs true facades")
        fig.tight_layout()
        path = out / f"facades_{oid}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        written.append(path)
    return written


def plot_topview(run: DetectionRun, out: Path, every: int = 10) -> Path | None:
    """Top view: estimated (red) vs true (blue) velocity arrows at the positions (Fig. 5-9)."""
    te = run.tracking
    if te is None or not te.t:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 7))
    for oid in sorted(te.t):
        pe, ve = np.asarray(te.p_est[oid])[::every], np.asarray(te.v_est[oid])[::every]
        pt, vt = np.asarray(te.p_true[oid])[::every], np.asarray(te.v_true[oid])[::every]
        ax.quiver(pt[:, 0], pt[:, 1], vt[:, 0], vt[:, 1], color="tab:blue", angles="xy", scale_units="xy", scale=2,
                  width=0.003, label=f"true {oid}")
        ax.quiver(pe[:, 0], pe[:, 1], ve[:, 0], ve[:, 1], color="tab:red", angles="xy", scale_units="xy", scale=2,
                  width=0.003, alpha=0.8, label=f"estimated {oid}")
    cams = np.array([f.p_W_cam for f in run.frames if f.p_W_cam is not None])
    if len(cams):
        ax.plot(cams[:, 0], cams[:, 1], "k^", ms=8, label="camera")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title("top view: velocities (arrow = 0.5 s of motion)")
    path = out / "topview.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def plot_runtime(run: DetectionRun, out: Path) -> Path:
    """Box plot of the per-frame detection and tracking times (ms)."""
    plt = _plt()
    frames = [f for f in run.frames if not f.no_pose]
    data = [[f.detect_ms for f in frames], [f.track_ms for f in frames], [f.detect_ms + f.track_ms for f in frames]]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.boxplot(data, showfliers=True)
    ax.set_xticks([1, 2, 3], ["detection", "tracking", "total"])
    ax.set_ylabel("time per frame (ms)")
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(f"runtime over {len(frames)} frames")
    path = out / "runtime.png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path
