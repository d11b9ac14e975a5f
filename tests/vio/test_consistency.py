"""Consistency of the VIO on synthetic vio-lab logs: the pose error's NEES against ``VioResult.cov_pose``.

Runs: ``run_vio_log(init="truth")`` on vio-lab logs of :data:`DURATION` s, seeds :data:`SEEDS`,
with the calibration and the IMU noise densities of the truth (``calib="truth"``). The filter
starts at the true pose and velocity with zero biases; its prior is set to the distribution of
that initial error: pose and velocity exact (stds :data:`EXACT`), biases with the stds the
generator draws them with (truth.json ``imu.accel_bias_init_std``, ``gyro_bias_init_std``).
So the error is a draw from the covariance from the first frame on, and the gauge (position
and yaw, unobservable) is the truth's: no alignment.

Errors per frame, against ``/truth/imu_state`` at the result's stamps (IMU clock):
dtheta = log(R_est^T R_true) in I (the state's right perturbation), dp = p_true - p_est in W,
against the blocks of ``cov_pose``; yaw: the world-z component of R_est dtheta against
e_z^T R_est P_theta R_est^T e_z.

Correlation between frames: one run's errors are strongly correlated (the whitened errors'
autocorrelation is still ~0.5 after 20-40 frames), so its frames are not independent samples
and the band of a mean over independent frames would be far too narrow. Each run counts
N_eff = N / tau samples, tau the integrated autocorrelation time of the whitened error
components (the largest of the three; Sokal's window M >= 5 tau; from rho, not rho^2, which
overstates tau for a mean of squares: the band is wider than needed). Runs are independent. The
mean NEES over all frames is taken as chi2(dof * sum N_eff) / sum N_eff and must lie between its
2.5 and 97.5 % quantiles. Yaw growth: the mean yaw NEES of the runs' last thirds over that of
their first thirds must stay below the 95 % quantile of F(nu_last, nu_first), nu = sum N_eff of
the thirds (a consistent filter has mean 1 in both).

Power: a covariance 4x too small or too large in the feature noise, or propagation without
process noise, fails these tests; first-estimate Jacobians on or off do not show here (mean
NEES within 0.1 of each other on these runs, within 0.05 on a 60 s run).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter
from scipy.stats import chi2, f

from mavtool.geometry import FloatArray
from mavtool.io.poses import read_pose_topic
from mavtool.io.truth import IMU_STATE, sidecar_path
from mavtool.lie import interpolate_poses, so3_log
from mavtool.odometry.run import run_vio_log
from mavtool.odometry.sources import open_vio_input
from mavtool.sim.generate import SynthOptions, synthesize
from mavtool.sim.scenarios import get_scenario
from mavtool.vio.params import VioParams

SEEDS = (0, 1, 2)
DURATION = 8.0  # s per log
EXACT = 1e-5  # prior std of the exact initial pose (rad, m) and velocity (m/s)


@dataclass(frozen=True)
class RunErrors:
    """One run's per-frame errors: dtheta (N, 3) rad in I, dp (N, 3) m in W, their covariance
    blocks (N, 3, 3), the yaw error (N,) rad and its variance (N,)."""

    dth: FloatArray
    dp: FloatArray
    P_th: FloatArray
    P_p: FloatArray
    yaw: FloatArray
    var_yaw: FloatArray
    resets: int


def _run(log: Path) -> RunErrors:
    inp = open_vio_input(log, calib="truth")
    assert inp.imu_params is not None
    gen = json.loads(sidecar_path(log).read_text())["imu"]
    base = VioParams()
    params = VioParams(
        imu=dataclasses.replace(inp.imu_params, init_accel_bias_std=gen["accel_bias_init_std"],
                                init_velocity_std=EXACT, init_position_std=EXACT, init_yaw_std=EXACT),
        frontend=base.frontend,
        filter=dataclasses.replace(base.filter, init_gyro_bias_std=gen["gyro_bias_init_std"]),
        triangulation=base.triangulation,
    )
    res = run_vio_log(inp, params, init="truth")
    truth = read_pose_topic(log, IMU_STATE)
    T, ok = interpolate_poses(truth.t, truth.T_W_X, res.t, 0.05)
    assert ok.all()
    R = res.R_W_I
    dth = so3_log(np.einsum("nji,njk->nik", R, T[:, :3, :3]))
    P_th = res.cov_pose[:, :3, :3]
    P_W = np.einsum("nij,njk,nlk->nil", R, P_th, R)  # the orientation error in W: R_est dtheta
    return RunErrors(dth, T[:, :3, 3] - res.p_W_I, P_th, res.cov_pose[:, 3:, 3:],
                     np.einsum("nj,nj->n", R[:, 2, :], dth), P_W[:, 2, 2], len(res.resets))


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[RunErrors]:
    out = []
    for seed in SEEDS:
        log = tmp_path_factory.mktemp("vio_lab") / f"lab{seed}.mcap"
        synthesize(get_scenario("vio-lab"), log, SynthOptions(duration_s=DURATION, seed=seed, show_progress=False))
        out.append(_run(log))
    return out


def _nees(e: FloatArray, P: FloatArray) -> FloatArray:
    return np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])


def _whitened(e: FloatArray, P: FloatArray) -> FloatArray:
    return np.linalg.solve(np.linalg.cholesky(P), e[..., None])[..., 0]


def tau_int(x: FloatArray) -> float:
    """Integrated autocorrelation time (samples) of a zero-mean series (Sokal's window)."""
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    spec = np.fft.rfft(x, 2 * n)
    acov = np.fft.irfft(spec * np.conj(spec), 2 * n)[:n]
    rho = acov / max(float(acov[0]), 1e-300)
    taus = 1.0 + 2.0 * np.cumsum(rho[1:n // 2])
    window = np.flatnonzero(np.arange(1, n // 2) >= 5.0 * taus)
    tau = taus[window[0]] if window.size else taus[-1] if taus.size else 1.0
    return float(max(tau, 1.0))


def n_eff(z: FloatArray) -> float:
    """Independent samples in the whitened errors z (N, k): N over the largest component's tau."""
    z = z.reshape(len(z), -1)
    return len(z) / max(tau_int(z[:, i]) for i in range(z.shape[1]))


def test_tau_int_of_known_series() -> None:
    rng = np.random.default_rng(0)
    assert tau_int(rng.normal(size=4000)) == pytest.approx(1.0, abs=0.15)
    a = 0.9  # AR(1): tau = (1 + a) / (1 - a) = 19
    x = lfilter([1.0], [1.0, -a], rng.normal(size=40000))
    assert tau_int(x) == pytest.approx(19.0, rel=0.15)


def test_runs_have_no_reset(runs: list[RunErrors]) -> None:
    assert [r.resets for r in runs] == [0] * len(runs)


@pytest.mark.parametrize("block", ["orientation", "position"])
def test_pose_nees_inside_the_95_percent_band(runs: list[RunErrors], block: str) -> None:
    pairs = [(r.dth, r.P_th) if block == "orientation" else (r.dp, r.P_p) for r in runs]
    nees = np.concatenate([_nees(e, P) for e, P in pairs])
    m = sum(n_eff(_whitened(e, P)) for e, P in pairs)
    lo, hi = chi2.ppf(0.025, 3 * m) / m, chi2.ppf(0.975, 3 * m) / m
    assert lo <= nees.mean() <= hi, f"{block}: mean NEES {nees.mean():.2f} outside [{lo:.2f}, {hi:.2f}] (N_eff {m:.1f})"


def test_yaw_nees_does_not_grow(runs: list[RunErrors]) -> None:
    first, last, nu_first, nu_last = [], [], 0.0, 0.0
    for r in runs:
        z = r.yaw / np.sqrt(r.var_yaw)
        k = len(z) // 3
        first.append(z[:k] ** 2)
        last.append(z[-k:] ** 2)
        nu_first += n_eff(z[:k])
        nu_last += n_eff(z[-k:])
    ratio = np.concatenate(last).mean() / np.concatenate(first).mean()
    limit = f.ppf(0.95, nu_last, nu_first)
    assert ratio <= limit, f"yaw NEES last third / first third {ratio:.2f} > {limit:.2f} (nu {nu_last:.1f}, {nu_first:.1f})"
