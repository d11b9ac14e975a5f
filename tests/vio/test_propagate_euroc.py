"""IMU propagation from the true state against EuRoC V1_02's ground truth (real flight; skips without ../shared/data).

Data: ``euroc/V1_02_imu_gt_40s``, 40 s of the ADIS16448 at 200 Hz and the ground truth (GT) at
40 Hz, both stamped on the IMU clock. EuRoC's GT body frame is the IMU (T_BS of imu0 is the
identity), so the GT row is the filter state: R_W_I = q_RS, p, v, b_g, b_a. This excerpt has no
imu0/sensor.yaml; the same sensor's densities are read from V1_01_easy_micro's (ADIS16448:
N_g 1.6968e-4 rad/s/sqrt(Hz), K_g 1.9393e-5, N_a 2.0e-3 m/s^2/sqrt(Hz), K_a 3.0e-3).

From the GT state at t0 the state is propagated over H = 0.1, 0.5, 1 and 2 s and the error
e = (dtheta, dv, dp) at t0 + H (dtheta = log(R_prop^T R_GT) in I) is compared with

    C = [Phi P0 Phi^T + Q_d](theta, v, p) + diag(s_th^2, s_v^2, s_p^2)   (GT error at t0 + H)

over starts 5 s ... 38 s (in flight), spaced max(H, 1) + 1 s so that the windows do not overlap
and their errors are nearly independent (the error's autocorrelation falls to ~0 within 1 s).

Starting at zero covariance, the NEES is 25-100 times too large (mean 9-dof NEES 240, 700, 870,
740 after 0.1, 0.5, 1, 2 s): the GT is itself an estimate. P0 holds its errors, measured on parts of the data
the NEES does not use (``_gt_error_model``):
- bias errors, from the still segment 1.0-3.5 s (the MAV on the ground, GT speed < 15 mm/s):
  the mean of a_m - b_a,GT - R_GT^T (0, 0, g) is 0.06 m/s^2 (s_ba = 0.034 per axis) and of
  w_m - b_g,GT 2.2 mrad/s (s_bg = 1.3 mrad/s per axis); the time alignment is right (a shift of
  the IMU by +-2, 5, 10 ms only makes the 1 s errors larger) and so is the gravity sign;
- s_th = 0.3 mrad, s_p = 0.2 mm: the GT orientation and position scatter about a quadratic over
  the still segment;
- s_v = 2.7 mm/s: the GT velocity against the central difference of the GT position, in flight.

Measured with that model (ADIS densities; non-overlapping flight starts; n = 18, 18, 17, 11):
median |dp| 0.4, 8.8, 26, 74 mm and |dv| 5.5, 32, 43, 103 mm/s and |dtheta| 0.28, 1.0, 1.5,
1.9 mrad after 0.1, 0.5, 1, 2 s; the mean 3-dof NEES (orientation, velocity, position) is
0.63/2.1/1.3 at 0.1 s, 2.3/3.8/4.2 at 0.5 s, 2.2/2.5/3.2 at 1 s, 1.2/1.9/1.9 at 2 s against the
95 % bands [1.98, 4.23], [1.98, 4.23], [1.95, 4.27], [1.73, 4.61]. So the errors stay within
what the model allows at every horizon (upper bound), and the model is tight (both bounds) at
0.5 and 1 s. It is conservative at 0.1 s (the GT's errors at two instants 0.1 s apart are
correlated, the GT being smoothed, so their difference is smaller than for independent ones)
and at 2 s (the in-flight accelerometer error is not a constant: its autocorrelation is 0.5 at
0.5 s and ~0 at 1 s, so a constant bias error over 2 s overstates it); those two horizons test
the upper bound only.

Not asserted, measured: the joint 9-dof NEES is 2.9, 11.8, 34, 82 (bands ~[7, 11]): the
constant-bias error ties dp to dv H / 2, and the real ~1 s correlated error does not; no
15-state white/random-walk model fits all horizons (K_a 0.02 ... 0.06 m/s^3/sqrt(Hz) moves the
failure from one horizon to the other). The ADIS densities are static values: in flight the
IMU's own spectrum at 40-60 Hz is 0.02-0.04 m/s^2/sqrt(Hz) and 0.4-0.9 mrad/s/sqrt(Hz).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from mavtool.geometry import FloatArray, quat_wxyz_to_matrix
from mavtool.io.euroc import EurocTruth, read_euroc
from mavtool.lie import so3_log
from mavtool.vio.params import ImuParams
from mavtool.vio.propagate import ImuSamples, propagate
from mavtool.vio.state import ImuState

STILL = (1.0, 3.5)  # s after the first IMU sample: the MAV on the ground
FLIGHT = (5.0, 39.9)  # s: starts and ends of the propagation windows
HORIZONS = (0.1, 0.5, 1.0, 2.0)  # s
TIGHT = (0.5, 1.0)  # horizons whose NEES must also reach the lower bound (module docstring)
ERR = np.r_[0:3, 6:9, 12:15]  # (dtheta, dv, dp) in the 15-dim error state
BLOCKS = {"orientation": slice(0, 3), "velocity": slice(3, 6), "position": slice(6, 9)}


@dataclass(frozen=True)
class Flight:
    """IMU samples and GT states on one clock (s since the first IMU sample)."""

    imu: ImuSamples
    t: FloatArray  # GT stamps
    R: FloatArray  # (n, 3, 3) R_W_I
    truth: EurocTruth

    def state(self, k: int) -> ImuState:
        tr = self.truth
        assert tr.v is not None and tr.b_g is not None and tr.b_a is not None
        return ImuState(self.t[k], self.R[k], tr.b_g[k], tr.v[k], tr.b_a[k], tr.p[k])


@dataclass(frozen=True)
class GtErrors:
    """Per-axis std of the GT's errors: orientation rad, gyro bias rad/s, velocity m/s, accel bias m/s^2, position m."""

    th: float
    bg: float
    v: float
    ba: float
    p: float

    def P0(self) -> FloatArray:
        return np.diag(np.repeat([self.th, self.bg, self.v, self.ba, self.p], 3) ** 2)

    def end(self) -> FloatArray:
        return np.diag(np.repeat([self.th, self.v, self.p], 3) ** 2)


@pytest.fixture(scope="module")
def euroc(shared_data: Path) -> tuple[Flight, ImuParams]:
    folder, still = shared_data / "euroc" / "V1_02_imu_gt_40s", shared_data / "euroc" / "V1_01_easy_micro"
    if not folder.is_dir() or not still.is_dir():
        pytest.skip("euroc/V1_02_imu_gt_40s or V1_01_easy_micro is absent from the shared data")
    f = read_euroc(folder, cameras=())
    assert f.truth is not None and f.truth.v is not None
    adis = read_euroc(still, cameras=()).imu  # the same ADIS16448's imu0/sensor.yaml
    np.testing.assert_array_equal(adis.T_B_S, np.eye(4))  # EuRoC's body frame is the IMU's
    n = adis.noise
    params = ImuParams(gyro_white=n["gyroscope_noise_density"], gyro_walk=n["gyroscope_random_walk"],
                       accel_white=n["accelerometer_noise_density"], accel_walk=n["accelerometer_random_walk"])
    t0 = f.imu.t_ns[0]
    imu = ImuSamples((f.imu.t_ns - t0) * 1e-9, f.imu.gyro, f.imu.accel)
    return Flight(imu, (f.truth.t_ns - t0) * 1e-9, quat_wxyz_to_matrix(f.truth.q_wxyz), f.truth), params


def _gt_error_model(fl: Flight, params: ImuParams) -> GtErrors:
    """The GT's errors measured where the NEES windows are not (module docstring)."""
    tr = fl.truth
    assert tr.v is not None and tr.b_g is not None and tr.b_a is not None
    m = (fl.imu.t >= STILL[0]) & (fl.imu.t < STILL[1])
    k = np.clip(np.searchsorted(fl.t, fl.imu.t[m]), 0, fl.t.size - 1)  # GT row of each sample
    f_rest = np.einsum("nji,j->ni", fl.R[k], [0.0, 0.0, params.gravity])  # specific force at rest, I
    ba = np.sqrt(np.mean(np.mean(fl.imu.a[m] - tr.b_a[k] - f_rest, axis=0) ** 2))
    bg = np.sqrt(np.mean(np.mean(fl.imu.w[m] - tr.b_g[k], axis=0) ** 2))
    g = (fl.t >= STILL[0]) & (fl.t < STILL[1])
    tt = fl.t[g]

    def scatter(x: FloatArray) -> float:
        fit = np.polynomial.polynomial.polyval(tt, np.polynomial.polynomial.polyfit(tt, x, 2)).T
        return float(np.sqrt(np.mean((x - fit) ** 2)))

    th = scatter(so3_log(np.einsum("ji,njk->nik", fl.R[g][0], fl.R[g])))
    p = scatter(tr.p[g])
    fly = (fl.t > FLIGHT[0]) & (fl.t < FLIGHT[1])
    v = float(np.sqrt(np.mean((tr.v - np.gradient(tr.p, fl.t, axis=0))[fly] ** 2)))
    return GtErrors(th, float(bg), v, float(ba), p)


def _starts(fl: Flight, H: float) -> list[int]:
    """GT rows of non-overlapping flight starts for horizon H (module docstring)."""
    out, t = [], FLIGHT[0]
    while t + H <= min(FLIGHT[1], fl.imu.t[-1]):
        out.append(int(np.searchsorted(fl.t, t)))
        t += max(H, 1.0) + 1.0
    return out


def _errors(fl: Flight, params: ImuParams, model: GtErrors, H: float,
            start: Callable[[ImuState], ImuState] | None = None) -> tuple[FloatArray, FloatArray]:
    """Errors (n, 9) and their covariances (n, 9, 9) over the starts; ``start`` maps the GT state
    to the state propagated (a planted error), None propagates the GT state."""
    tr = fl.truth
    assert tr.v is not None
    steps = round(H / float(np.median(np.diff(fl.t))))
    es, Cs = [], []
    for k in _starts(fl, H):
        x0 = fl.state(k)
        pr = propagate(start(x0) if start else x0, fl.imu, fl.t[k + steps], params)
        j, x = k + steps, pr.state
        es.append(np.concatenate([so3_log(x.R.T @ fl.R[j]), tr.v[j] - x.v, tr.p[j] - x.p]))
        Cs.append((pr.Phi @ model.P0() @ pr.Phi.T + pr.Q_d)[np.ix_(ERR, ERR)] + model.end())
    return np.array(es), np.array(Cs)


def _mean_nees(e: FloatArray, C: FloatArray, sl: slice) -> float:
    return float(np.mean(np.einsum("ni,ni->n", e[:, sl], np.linalg.solve(C[:, sl, sl], e[:, sl, None])[..., 0])))


def _band(n: int, dof: int = 3) -> tuple[float, float]:
    """95 % band of the mean of n independent chi-square(dof) values."""
    return chi2.ppf(0.025, dof * n) / n, chi2.ppf(0.975, dof * n) / n


def test_gt_error_model_is_what_the_docstring_states(euroc: tuple[Flight, ImuParams]) -> None:
    fl, params = euroc
    tr = fl.truth
    assert tr.v is not None
    still = (fl.t >= STILL[0]) & (fl.t < STILL[1])
    assert np.linalg.norm(tr.v[still], axis=1).max() < 0.02  # on the ground
    assert np.ptp(tr.p[still], axis=0).max() < 3e-3
    assert np.linalg.norm(tr.v[(fl.t > FLIGHT[0] + 5) & (fl.t < FLIGHT[1])], axis=1).max() > 1.5  # in flight
    m = _gt_error_model(fl, params)
    assert 0.025 < m.ba < 0.045 and 0.8e-3 < m.bg < 1.8e-3
    assert 0.15e-3 < m.th < 0.45e-3 and 0.1e-3 < m.p < 0.35e-3 and 2e-3 < m.v < 3.5e-3


@pytest.mark.parametrize("H", HORIZONS)
def test_propagation_from_truth_nees_within_band(euroc: tuple[Flight, ImuParams], H: float) -> None:
    fl, params = euroc
    e, C = _errors(fl, params, _gt_error_model(fl, params), H)
    lo, hi = _band(len(e))
    for name, sl in BLOCKS.items():
        nees = _mean_nees(e, C, sl)
        assert nees < hi, f"{name} NEES {nees:.2f} above the band [{lo:.2f}, {hi:.2f}] after {H} s"
        if H in TIGHT:
            assert nees > lo, f"{name} NEES {nees:.2f} below the band [{lo:.2f}, {hi:.2f}] after {H} s"


def _no_accel_bias(x: ImuState) -> ImuState:
    return replace(x, b_a=np.zeros(3))


def _no_gyro_bias(x: ImuState) -> ImuState:
    return replace(x, b_g=np.zeros(3))


def _transposed_orientation(x: ImuState) -> ImuState:
    return replace(x, R=x.R.T)  # R_I_W taken for R_W_I (the conjugate quaternion)


PLANTED: dict[str, tuple[Callable[[ImuState], ImuState] | None, float | None]] = {
    "accel bias left out": (_no_accel_bias, None),
    "gyro bias left out": (_no_gyro_bias, None),
    "R_I_W for R_W_I": (_transposed_orientation, None),
    "gravity 1 % small": (None, 0.99),
}


@pytest.mark.parametrize("name", PLANTED)
def test_planted_error_exceeds_the_band(euroc: tuple[Flight, ImuParams], name: str) -> None:
    fl, params = euroc
    model = _gt_error_model(fl, params)  # from the correct data and gravity
    start, g_scale = PLANTED[name]
    wrong = replace(params, gravity=params.gravity * g_scale) if g_scale else params
    e, C = _errors(fl, wrong, model, 1.0, start)
    _, hi = _band(len(e))
    worst = max(_mean_nees(e, C, sl) for sl in BLOCKS.values())
    assert worst > 3 * hi, f"{name}: largest block NEES {worst:.2f} within 3x the band's top {hi:.2f}"
