"""Reading N, K, B off Allan curves: accuracy on seeded synthetic IMU noise (thesis Table A-1)."""

from __future__ import annotations

import numpy as np
import pytest

from mavtool.calib.allan_analysis import AllanParams, analyse_sensor, analyse_streams
from mavtool.calib.allan_fit import FitParams
from mavtool.calib.imu_stream import ImuSeries, ImuStreams

# Table A-1: accel white m/s^2/sqrt(Hz), accel walk m/s^3/sqrt(Hz), gyro white rad/s/sqrt(Hz), gyro walk rad/s^2/sqrt(Hz)
ACC_N, ACC_K, GYR_N, GYR_K = 1.317e-3, 3.163e-4, 1.143e-4, 3.013e-6
T0 = 1_700_000_000_000_000_000


def imu_noise(rng: np.random.Generator, n: int, rate: float, white: float, walk: float) -> np.ndarray:
    """(n, 3): white noise of density ``white`` (sigma_d = N sqrt(f)) plus a bias random walk of
    density ``walk`` (per-step sigma K / sqrt(f)), plus a constant offset (gravity, bias)."""
    w = rng.standard_normal((n, 3)) * white * np.sqrt(rate)
    b = np.cumsum(rng.standard_normal((n, 3)) * walk / np.sqrt(rate), axis=0)
    return w + b + np.array([0.05, -0.1, 9.81])


def stamps(n: int, rate: float) -> np.ndarray:
    return T0 + np.round(np.arange(n) * 1e9 / rate).astype(np.int64)


@pytest.fixture(scope="module")
def four_hours() -> ImuStreams:
    rng = np.random.default_rng(20261213)
    fa, fg = 250.0, 200.0
    na, ng = int(4 * 3600 * fa), int(4 * 3600 * fg)
    accel = ImuSeries("accel", "/camera/accel/sample", stamps(na, fa), imu_noise(rng, na, fa, ACC_N, ACC_K))
    gyro = ImuSeries("gyro", "/camera/gyro/sample", stamps(ng, fg), imu_noise(rng, ng, fg, GYR_N, GYR_K) - 9.81)
    return ImuStreams("synthetic", accel, gyro, None)


def test_four_hour_log_recovers_table_a1(four_hours: ImuStreams) -> None:
    r = analyse_streams(four_hours)
    assert r.accel.rate_hz == pytest.approx(250.0, rel=1e-9)
    assert r.gyro.rate_hz == pytest.approx(200.0, rel=1e-9)
    assert r.accel.taus[-1] == pytest.approx(3600.0, rel=1e-3)  # up to T/4
    for axis in r.accel.axes:
        assert axis.white is not None and axis.random_walk is not None
        assert axis.white.value == pytest.approx(ACC_N, rel=0.03)
        assert axis.random_walk.value == pytest.approx(ACC_K, rel=0.20)
        assert axis.random_walk.tau_lo_s > 3 * np.sqrt(3) * ACC_N / ACC_K * 0.9  # only where the slope is +1/2
        assert axis.random_walk.uncertainty > 0
    for k, axis in enumerate(r.accel.axes):  # B = min ADEV / 0.664, a separate number from K
        assert axis.bias_instability.tau_s < axis.random_walk.tau_lo_s  # type: ignore[union-attr]
        assert axis.bias_instability.value == pytest.approx(r.accel.adev[:, k].min() / 0.664, rel=1e-12)
    for axis in r.gyro.axes:
        assert axis.white is not None
        assert axis.white.value == pytest.approx(GYR_N, rel=0.03)
        if axis.random_walk is not None:  # the gyro +1/2 region is short in 4 h: within 3 of its sigmas
            assert abs(axis.random_walk.value - GYR_K) < 3 * axis.random_walk.uncertainty
    # combined values: max over axes by default, mean on request
    assert r.accel.combined.method == "max"
    assert r.accel.combined.white_noise_density is not None
    assert r.accel.combined.white_noise_density.value == max(a.white.value for a in r.accel.axes if a.white)


def test_white_noise_only_gives_no_random_walk() -> None:
    rng = np.random.default_rng(99)
    rate, n = 200.0, (1800 * 200)
    series = ImuSeries("gyro", None, stamps(n, rate), rng.standard_normal((n, 3)) * GYR_N * np.sqrt(rate))
    s = analyse_sensor(series, "synthetic", AllanParams())
    for axis in s.axes:
        assert axis.random_walk is None
        assert axis.white is not None and axis.white.value == pytest.approx(GYR_N, rel=0.01)
        assert axis.white.tau_lo_s < 0.01 and axis.white.tau_hi_s > 20.0  # > 3 decades of the record
        assert axis.random_walk_needed_log_s is not None and axis.random_walk_needed_log_s > 1800.0
        assert "no +1/2 slope region" in (axis.random_walk_note or "")
        assert axis.bias_instability.tau_s > 100.0  # no floor: the minimum sits at the long end
    assert s.combined.random_walk is None


def test_mean_combination_and_fit_params() -> None:
    rng = np.random.default_rng(5)
    rate, n = 100.0, 100_000
    scale = np.array([1.0, 2.0, 3.0])
    series = ImuSeries("accel", None, stamps(n, rate), rng.standard_normal((n, 3)) * scale * 1e-3 * np.sqrt(rate))
    s = analyse_sensor(series, "synthetic", AllanParams(combine="mean"))
    assert s.combined.white_noise_density is not None
    assert s.combined.white_noise_density.value == pytest.approx(2e-3, rel=0.02)
    # a stricter slope tolerance never widens the fit region
    strict = analyse_sensor(series, "synthetic", AllanParams(fit=FitParams(slope_tol=0.02)))
    for a, b in zip(s.axes, strict.axes, strict=True):
        assert a.white is not None
        if b.white is not None:
            assert b.white.n_points <= a.white.n_points
    with pytest.raises(ValueError, match="combine"):
        AllanParams(combine="median")
    p = AllanParams.from_dict({"taus_per_decade": 10, "fit": {"slope_tol": 0.05}})
    assert p.fit.slope_tol == 0.05 and p.taus_per_decade == 10


def test_interpolated_united_accel_white_noise_not_biased() -> None:
    """realsense-ros linear_interpolation: 250 Hz accel interpolated to 400 Hz gyro stamps depresses
    the ADEV at the shortest taus; those points are trimmed, the 1 s reading stays right."""
    rng = np.random.default_rng(31)
    ta = np.arange(250 * 1800) / 250.0
    y = rng.standard_normal((ta.size, 3)) * ACC_N * np.sqrt(250.0)
    tg = np.arange(400 * 1799) / 400.0 + 3e-4
    yi = np.stack([np.interp(tg, ta, y[:, k]) for k in range(3)], axis=1)
    s = analyse_sensor(ImuSeries("accel", "/camera/imu", stamps(tg.size, 400.0), yi), "synthetic", AllanParams())
    for axis in s.axes:
        assert axis.white is not None
        assert axis.white.value == pytest.approx(ACC_N, rel=0.02)
        assert axis.white.tau_lo_s > 0.01  # the smoothed short taus are not in the fit
