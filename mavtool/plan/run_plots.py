"""PNG plots of planning runs (paper Fig. 6): distance over time, its histogram, solve times, top view
(:func:`write_run_plots` writes all four).

matplotlib is imported inside each function with the Agg backend.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mavtool.io.output import atomic_path
from mavtool.plan.simulate import RunResult


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _closest_series(run: RunResult, max_lines: int = 4) -> list[tuple[str, np.ndarray]]:
    """Per-obstacle distance series when few obstacles, else the minimum over obstacles."""
    if run.distances.shape[1] == 0:
        return []
    if run.distances.shape[1] <= max_lines:
        return [(f"obstacle {o.obstacle_id}", run.distances[:, j]) for j, o in enumerate(run.scenario.obstacles)]
    return [("closest obstacle", np.min(run.distances, axis=1))]


def plot_distance_time(runs: list[RunResult], path: Path, r_mav: float, clip: float = 5.0) -> None:
    """Fig. 6a: centre-to-ellipsoid-surface distance over time, every run."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    colors = ["tab:purple", "tab:blue", "tab:green", "tab:orange"]
    for run in runs:
        for j, (label, d) in enumerate(_closest_series(run)):
            ax.plot(run.t, np.minimum(d, clip), color=colors[j % len(colors)], lw=0.8, alpha=0.7, label=label if run is runs[0] else None)
    ax.axhline(r_mav, color="red", ls="--", label=f"MAV radius {r_mav} m")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance to ellipsoid surface (m)")
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{runs[0].scenario.name}: distance to obstacles ({len(runs)} runs)")
    _save(fig, path)


def plot_distance_hist(runs: list[RunResult], path: Path, r_mav: float, r_obs: float | None = None, clip: float = 5.0) -> None:
    """Fig. 6b: histogram of all distances (per sample, closest obstacle) over all runs."""
    plt = _plt()
    d = np.concatenate([np.min(r.distances, axis=1) for r in runs if r.distances.shape[1]]) if runs else np.zeros(0)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(np.minimum(d, clip), bins=60, color="tab:blue")
    ax.axvline(r_mav, color="red", ls="--", label=f"MAV radius {r_mav} m")
    if r_obs is not None:
        ax.axvline(r_obs, color="green", ls="--", label=f"collision-cost threshold r_o {r_obs} m (centre)")
    ax.set_xlabel("distance to closest ellipsoid surface (m)")
    ax.set_ylabel("samples")
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_solve_times(solve_ms: dict[str, np.ndarray], path: Path, dt_ms: float) -> None:
    """Fig. 6c: box plot of MPC solve times (ms)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 4))
    labels = list(solve_ms)
    ax.boxplot([solve_ms[k] for k in labels], showfliers=True)
    ax.set_xticks(range(1, len(labels) + 1), labels)
    ax.axhline(dt_ms, color="red", ls="--", label=f"dt = {dt_ms:g} ms")
    ax.set_ylabel("solve time (ms)")
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_top_view(runs: list[RunResult], path: Path) -> None:
    """Top view of the MAV paths with the static obstacles and the walking lines of moving ones.

    When the runs have different obstacle layouts (forest seeds) only the first run is drawn.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 6))
    run0 = runs[0]
    if not all(_same_layout(run0, r) for r in runs[1:]):
        runs = runs[:1]  # each seed has its own obstacles (forest): show the first run only
    for j, o in enumerate(run0.scenario.obstacles):
        if o.speed == 0.0:
            ax.add_patch(plt.matplotlib.patches.Ellipse(o.a[:2], 2 * o.semi_axes[0], 2 * o.semi_axes[1], angle=np.degrees(o.yaw), color="gold"))
        else:
            ax.plot(run0.obstacle_p[j, :, 0], run0.obstacle_p[j, :, 1], color="gold", lw=3, alpha=0.6)
    for r in runs:
        ax.plot(r.p[:, 0], r.p[:, 1], lw=0.8, color="tab:red" if r.collisions else ("tab:blue" if r.success else "tab:gray"))
    ax.plot(*run0.scenario.start[:2], "ko")
    ax.plot(*run0.scenario.goal[:2], "g*", ms=12)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    which = f"seed {run0.seed}" if len(runs) == 1 else f"{len(runs)} runs"
    ax.set_title(f"{run0.scenario.name} ({which}): MAV paths (blue success, red collision, grey timeout)")
    _save(fig, path)


def _same_layout(a: RunResult, b: RunResult) -> bool:
    oa, ob = a.scenario.obstacles, b.scenario.obstacles
    return len(oa) == len(ob) and all(
        np.allclose(x.a, y.a) and np.allclose(x.b, y.b) and np.allclose(x.semi_axes, y.semi_axes) for x, y in zip(oa, ob, strict=True)
    )


def _save(fig: Any, path: Path) -> None:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


#: the files :func:`write_run_plots` writes
PLOT_NAMES = ("distance_time.png", "distance_hist.png", "solve_times.png", "top_view.png")


def write_run_plots(runs: list[RunResult], out_dir: str | Path, solver: str, r_mav: float, dt: float) -> list[Path]:
    """The four plots of :data:`PLOT_NAMES` in ``out_dir`` (made when missing): distances to the MAV
    sphere of radius ``r_mav`` (m), solve times of ``solver`` against the MPC step ``dt`` (s), top view."""
    from mavtool.io.output import make_dirs

    out = make_dirs(out_dir)
    time_png, hist_png, solve_png, top_png = paths = [out / n for n in PLOT_NAMES]
    plot_distance_time(runs, time_png, r_mav)
    plot_distance_hist(runs, hist_png, r_mav)
    plot_solve_times({solver: np.concatenate([r.solve_ms for r in runs])}, solve_png, dt * 1e3)
    plot_top_view(runs, top_png)
    return paths

