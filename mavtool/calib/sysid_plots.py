"""PNG plot of the identification: measured vs predicted responses on the validation part."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mavtool.calib.sysid import SysidResult
from mavtool.io.output import atomic_path, make_dirs

_UNITS = {"vz": ("v_z", "m/s", 1.0), "phi": ("roll", "deg", 180 / np.pi), "theta": ("pitch", "deg", 180 / np.pi),
          "v_fwd": ("v forward", "m/s", 1.0), "v_left": ("v left", "m/s", 1.0)}


def plot_sysid(result: SysidResult, out_dir: str | Path) -> list[Path]:
    """Write ``sysid_validation.png``: each channel measured vs simulated by the fitted model."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    make_dirs(out)
    keys = list(result.measured)
    fig, ax = plt.subplots(len(keys), 1, figsize=(10, 2.1 * len(keys)), sharex=True)
    for a, k in zip(ax, keys, strict=True):
        label, unit, scale = _UNITS.get(k, (k, "", 1.0))
        a.plot(result.t_val, result.measured[k] * scale, lw=1.2, label="measured (mocap)")
        a.plot(result.t_val, result.predicted[k] * scale, lw=0.9, ls="--", label="model")
        v = result.validation[k]
        a.set_ylabel(f"{label} [{unit}]")
        a.set_title(f"{label}: R^2 {v['r2']:.3f}, RMSE {v['rmse'] * scale:.3g} {unit}", fontsize=9)
    ax[0].legend(fontsize=8)
    ax[-1].set_xlabel("time [s] (validation part; model restarted from the measured state every window)")
    fig.tight_layout()
    p = out / "sysid_validation.png"
    with atomic_path(p) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return [p]
