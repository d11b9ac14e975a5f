"""PNG plot of the identification: measured vs predicted responses in the validation windows."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mavtool.calib.sysid import SysidResult
from mavtool.io.output import atomic_path, make_dirs

_UNITS = {"vz": ("v_z", "m/s", 1.0), "phi": ("roll", "deg", 180 / np.pi), "theta": ("pitch", "deg", 180 / np.pi),
          "wz": ("yaw rate", "deg/s", 180 / np.pi),
          "v_fwd": ("v forward", "m/s", 1.0), "v_left": ("v left", "m/s", 1.0)}


def plot_sysid(result: SysidResult, out_dir: str | Path) -> list[Path]:
    """Write ``sysid_validation.png``: each validated channel measured vs simulated by the fitted model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    make_dirs(out)
    keys = list(result.measured)
    fig, axes = plt.subplots(max(len(keys), 1), 1, figsize=(10, 2.1 * max(len(keys), 1)), squeeze=False)
    ax = axes[:, 0]
    for a, k in zip(ax, keys, strict=False):
        label, unit, scale = _UNITS.get(k, (k, "", 1.0))
        t = result.t_trace.get(k, result.t_val)
        a.plot(t, result.measured[k] * scale, lw=1.2, label="measured (mocap)")
        a.plot(t, result.predicted[k] * scale, lw=0.9, ls="--", label="model")
        v = result.validation[k]
        a.set_ylabel(f"{label} [{unit}]")
        a.set_title(f"{label}: R^2 {v['r2']:.3f}, RMSE {v['rmse'] * scale:.3g} {unit}", fontsize=9)
    ax[0].legend(fontsize=8)
    if not keys:
        ax[0].set_title("no channel was validated", fontsize=9)
    ax[-1].set_xlabel("time [s] (validation windows end to end; the model started from the measured value in each)")
    fig.tight_layout()
    p = out / "sysid_validation.png"
    with atomic_path(p) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return [p]
