"""PNG plots of the camera-mocap calibration: convergence (Fig. A-4) and floor check (Fig. A-5)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mavtool.calib.mocap_calibrate import CalibMocapResult
from mavtool.calib.mocap_estimate import pose_errors
from mavtool.io.output import atomic_path, make_dirs


def plot_calibration(result: CalibMocapResult, out_dir: str | Path) -> list[Path]:
    """Write ``calib_mocap_convergence.png`` (online estimate vs the batch result, and the
    marker position from mocap vs from camera + calibration) and, with depth, ``calib_mocap_floor.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    make_dirs(out)
    paths = []
    on = result.online
    t = on.t - on.t[0]
    T_ref = result.batch.estimate.T
    dt, dr = pose_errors(on.T, T_ref)
    T_W_M_est = result.T_W_C_pattern @ np.linalg.inv(on.T)
    fig, ax = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t, dt * 1e3, label="translation")
    ax[0].set_ylabel("online - batch [mm]")
    ax0b = ax[0].twinx()
    ax0b.plot(t, dr, color="C1", label="rotation")
    ax0b.set_ylabel("rotation [deg]", color="C1")
    ax[0].set_title(f"online estimate of T_M_C (alpha = {on.alpha:g}) against the batch estimate")
    for k, name in enumerate("xyz"):
        ax[1].plot(t, result.T_W_M_frames[:, k, 3], color=f"C{k}", lw=1.5, label=f"mocap {name}")
        ax[1].plot(t, T_W_M_est[:, k, 3], color=f"C{k}", lw=0.8, ls="--", label=f"camera + T_M_C {name}")
    ax[1].set_ylabel("marker position [m]")
    ax[1].legend(ncol=3, fontsize=7)
    ax[2].plot(t, result.batch.residual_translation_m * 1e3, ".", ms=2, label="per-frame |t - t_batch| [mm]")
    ax[2].plot(t, result.batch.residual_rotation_deg, ".", ms=2, label="per-frame rotation residual [deg]")
    ax[2].set_xlabel("time [s]")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    p = out / "calib_mocap_convergence.png"
    with atomic_path(p) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    paths.append(p)
    if result.floor is not None:
        f = result.floor
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        ax[0].hist(f.z_before, bins=80, color="C3")
        ax[0].set_title(f"before (M as camera): RMS {f.rms_before_m:.3f} m")
        ax[1].hist(f.z_after, bins=80, color="C2")
        ax[1].set_title(f"after (calibrated T_M_C): RMS {f.rms_after_m:.3f} m")
        for a in ax:
            a.set_xlabel("floor point height z_W [m]")
        fig.tight_layout()
        p = out / "calib_mocap_floor.png"
        with atomic_path(p) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        paths.append(p)
    return paths
