"""Allan deviation plot per sensor (thesis Fig. A-1): ADEV per axis with its confidence band,
the fitted -1/2 (red dashed) and +1/2 (blue dashed) lines and the read points at tau = 1 s and 3 s.
"""

from __future__ import annotations

import os

import numpy as np

from mavtool.calib.allan_analysis import AXES, SensorResult
from mavtool.io.output import atomic_path

_COLORS = ("tab:orange", "tab:green", "tab:purple")


def plot_sensor(path: str | os.PathLike[str], s: SensorResult) -> None:
    """Write a PNG of sensor ``s``'s Allan deviation curves (log-log, tau in s), atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=110)
    tau = s.taus
    t_line = np.logspace(np.log10(tau[0]), np.log10(max(tau[-1], 3.0)), 50)
    for k, name in enumerate(AXES[: s.adev.shape[1]]):
        col = _COLORS[k]
        ax.fill_between(tau, s.ci.lower[:, k], s.ci.upper[:, k], color=col, alpha=0.2, linewidth=0)
        ax.loglog(tau, s.adev[:, k], color=col, label=f"{name}")
        r = s.axes[k]
        if r.white is not None:
            ax.loglog(t_line, r.white.at(t_line), "--", color="red", linewidth=0.9)
            ax.loglog([r.white.read_tau_s], [r.white.value], "o", color="red", markersize=5)
        if r.random_walk is not None:
            ax.loglog(t_line, r.random_walk.at(t_line), "--", color="blue", linewidth=0.9)
            ax.loglog([r.random_walk.read_tau_s], [r.random_walk.value], "s", color="blue", markersize=5)
        bi = r.bias_instability
        ax.loglog([bi.tau_s], [bi.min_adev], "v", color=col, markersize=6)
    reads = [f.value for r in s.axes for f in (r.white, r.random_walk) if f is not None]
    lo = float(min(np.nanmin(s.ci.lower), *reads)) * 0.5 if reads else float(np.nanmin(s.ci.lower)) * 0.5
    hi = float(np.nanmax(s.ci.upper)) * 2.0
    ax.set_ylim(lo, hi)
    ax.set_xlim(tau[0] * 0.8, max(tau[-1], 3.0) * 1.25)
    c = s.combined
    parts = []
    if c.white_noise_density is not None:
        parts.append(f"N = {c.white_noise_density.value:.4g} {s.units['white_noise_density']}")
    parts.append(
        "K = " + (f"{c.random_walk.value:.4g} {s.units['random_walk']}" if c.random_walk is not None else "not identified")
    )
    ax.set_title(f"{s.sensor} ({s.topic or 'table'}): " + ", ".join(parts) + f" [{c.method} of axes]", fontsize=9)
    ax.set_xlabel("averaging time tau [s]")
    ax.set_ylabel(f"overlapping Allan deviation [{s.units['sample']}]")
    ax.grid(True, which="both", alpha=0.3)
    ax.plot([], [], "--", color="red", label="white noise fit (-1/2), o read at 1 s")
    ax.plot([], [], "--", color="blue", label="random walk fit (+1/2), square read at 3 s")
    ax.plot([], [], "v", color="gray", label="minimum (bias instability x 0.664)")
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
