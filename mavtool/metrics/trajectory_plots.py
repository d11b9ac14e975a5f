"""Plots of a VIO evaluation (thesis Fig. 4-4 style): aligned trajectories in top and side
view, translational ATE over time, RPE box plots per estimate. PNG files via matplotlib (Agg).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from mavtool.io.output import atomic_path, make_dirs
from mavtool.metrics.trajectory_eval import EstimateResult
from mavtool.trajectory import Trajectory

#: the files :func:`plot_evaluation` writes into its folder
PLOT_NAMES: tuple[str, ...] = ("trajectories.png", "ate_over_time.png", "rpe_box.png")


def plot_evaluation(gt: Trajectory, results: Sequence[EstimateResult], out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write trajectories.png, ate_over_time.png and rpe_box.png into ``out_dir``; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = make_dirs(out_dir)
    written: list[Path] = []

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    for ax, (a, b, title) in zip(axes, [(0, 1, "top view (x-y)"), (0, 2, "side view (x-z)")], strict=True):
        ax.plot(gt.p_W[:, a], gt.p_W[:, b], color="0.3", lw=1.5, ls="--", label=f"ground truth ({gt.name})")
        for r in results:
            ax.plot(r.est_aligned.p_W[:, a], r.est_aligned.p_W[:, b], lw=1.0, label=r.label)
        ax.set_xlabel("xyz"[a] + " [m]")
        ax.set_ylabel("xyz"[b] + " [m]")
        ax.set_title(title)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    method = results[0].alignment.method if results else "none"
    fig.suptitle(f"Estimates aligned to ground truth ({method}, first {results[0].alignment.n if results else 0} poses)")
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_NAMES[0]))

    fig, ax = plt.subplots(figsize=(10, 4))
    for r in results:
        t0 = r.pairs.ref.t[0]
        ax.plot(r.ate.t - t0, r.ate.trans, lw=1.0, label=r.label)
    ax.set_xlabel("time since first matched pose [s]")
    ax.set_ylabel("translational ATE [m]")
    ax.set_title("Absolute trajectory error over time")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_NAMES[1]))

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    labels = [r.label for r in results]
    axes[0].boxplot([r.rpe.trans for r in results], tick_labels=labels, showfliers=True)
    axes[0].set_ylabel("translational RPE [m]")
    axes[1].boxplot([r.rpe.rot_deg for r in results], tick_labels=labels, showfliers=True)
    axes[1].set_ylabel("rotational RPE [deg]")
    if results:
        delta, unit, _ = results[0].rpe_params
        fig.suptitle(f"Relative pose error over {delta:g} {unit}")
    for ax in axes:
        ax.grid(True, axis="y", alpha=0.3)
        ax.tick_params(axis="x", labelrotation=20)
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_NAMES[2]))
    return written


def _save(fig: object, path: Path) -> Path:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")  # type: ignore[attr-defined]
    plt.close(fig)  # type: ignore[arg-type]
    return path
