"""Reading N, K, B off Allan curves: accuracy on seeded synthetic IMU noise (thesis Table A-1)."""

from __future__ import annotations

import numpy as np
import pytest

from mavtool.calib.allan_analysis import AllanParams, analyse_sensor, analyse_streams
from mavtool.calib.allan_fit import FitParams
from mavtool.io.imu import ImuSeries, ImuStreams
from tests.calib.test_allan_numerics import edf_table5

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


def sigma_min_closed_form(white: float, walk: float) -> tuple[float, float]:
    """Minimum of sigma^2(tau) = N^2 / tau + K^2 tau / 3 (white noise plus random walk, IEEE 952):
    at tau* = sqrt(3) N / K, sigma_min = sqrt(2 N K / sqrt(3)). Returns (tau* s, sigma_min)."""
    return np.sqrt(3.0) * white / walk, np.sqrt(2.0 * white * walk / np.sqrt(3.0))


#: ratio of the ADEV flicker floor to the bias instability B (IEEE 952): sqrt(2 ln 2 / pi) ~ 0.664
FLICKER_FLOOR = np.sqrt(2.0 * np.log(2.0) / np.pi)


def white_rel_sigma(n_samples: int, m: int) -> float:
    """Relative std of one overlapping-ADEV point of white (rate) noise: 1 / sqrt(2 edf), edf of
    SP1065 Table 5 (white FM, N = n_samples + 1 phase points)."""
    edf = edf_table5(np.array(n_samples + 1.0), np.array(float(m)), "white_fm")
    return float(1.0 / np.sqrt(2.0 * edf))


@pytest.fixture(scope="module")
def ensemble() -> dict[str, dict[str, np.ndarray]]:
    """Relative errors of K and B read off 8 seeded 4-hour records per sensor, at 10 Hz (the spread
    of the +1/2 region and of the minimum depends on tau / T, not on the sample rate; white noise of
    the same density): the empirical spread the 4-hour test's tolerances come from."""
    rate, n = 10.0, int(4 * 3600 * 10.0)
    out: dict[str, dict[str, np.ndarray]] = {}
    for name, white, walk in (("accel", ACC_N, ACC_K), ("gyro", GYR_N, GYR_K)):
        b_true = sigma_min_closed_form(white, walk)[1] / FLICKER_FLOOR
        k_err, b_err = [], []
        for seed in range(8):
            y = imu_noise(np.random.default_rng([7, seed]), n, rate, white, walk)
            for axis in analyse_sensor(ImuSeries(name, None, stamps(n, rate), y), "synthetic", AllanParams()).axes:
                if axis.random_walk is not None:
                    k_err.append(axis.random_walk.value / walk - 1.0)
                b_err.append(axis.bias_instability.value / b_true - 1.0)
        out[name] = {"K": np.array(k_err), "B": np.array(b_err)}
    return out


def test_ensemble_readings_are_unbiased(ensemble: dict[str, dict[str, np.ndarray]]) -> None:
    """Over the ensemble, the mean K and B errors are within 3 standard errors of zero."""
    for name in ("accel", "gyro"):
        for key in ("K", "B"):
            e = ensemble[name][key]
            assert e.size >= 20  # the +1/2 region is found on (almost) every axis
            assert abs(e.mean()) < 3 * e.std(ddof=1) / np.sqrt(e.size), (name, key, e.mean())


@pytest.fixture(scope="module")
def four_hours() -> ImuStreams:
    rng = np.random.default_rng(20261213)
    fa, fg = 250.0, 200.0
    na, ng = int(4 * 3600 * fa), int(4 * 3600 * fg)
    accel = ImuSeries("accel", "/camera/accel/sample", stamps(na, fa), imu_noise(rng, na, fa, ACC_N, ACC_K))
    gyro = ImuSeries("gyro", "/camera/gyro/sample", stamps(ng, fg), imu_noise(rng, ng, fg, GYR_N, GYR_K) - 9.81)
    return ImuStreams("synthetic", accel, gyro, None)


#: K errors reached on the 4-hour record of :func:`four_hours` (measured 2.5 %, -2.9 %, 3.3 %): the regression guard
ACC_K_REL_TOL = 0.05


def test_four_hour_log_recovers_table_a1(four_hours: ImuStreams, ensemble: dict[str, dict[str, np.ndarray]]) -> None:
    r = analyse_streams(four_hours)
    assert r.accel.rate_hz == pytest.approx(250.0, rel=1e-9)
    assert r.gyro.rate_hz == pytest.approx(200.0, rel=1e-9)
    assert r.accel.taus[-1] == pytest.approx(3600.0, rel=1e-3)  # up to T/4
    for s, series, white, walk in ((r.accel, four_hours.accel, ACC_N, ACC_K), (r.gyro, four_hours.gyro, GYR_N, GYR_K)):
        # N: within 4 sigma of the ADEV point at 1 s alone (the fit over the -1/2 region does better)
        tol_n = 4 * white_rel_sigma(series.t_ns.size, round(s.rate_hz))
        assert tol_n < 0.02
        spread_k = ensemble[s.sensor]["K"].std(ddof=1)
        k_err = []
        for axis in s.axes:
            assert axis.white is not None and axis.random_walk is not None
            assert axis.white.value == pytest.approx(white, rel=tol_n)
            if s.sensor == "accel":  # only where the slope is +1/2 (the gyro's region is short in 4 h)
                assert axis.random_walk.tau_lo_s > 3 * np.sqrt(3) * white / walk * 0.9
            k_err.append(axis.random_walk.value / walk - 1.0)
        # each axis within 4, the mean of the three axes within 3 standard errors of the ensemble spread
        assert np.all(np.abs(k_err) < 4 * spread_k), (s.sensor, k_err, spread_k)
        assert abs(np.mean(k_err)) < 3 * spread_k / np.sqrt(3), (s.sensor, k_err, spread_k)
        if s.sensor == "accel":
            assert np.all(np.abs(k_err) < ACC_K_REL_TOL), k_err
        # B (minimum ADEV / 0.664) against the closed-form minimum of the white + random-walk curve
        tau_star, sigma_min = sigma_min_closed_form(white, walk)
        spread_b = ensemble[s.sensor]["B"].std(ddof=1)
        b_err = []
        for axis in s.axes:
            assert 0.7 * tau_star < axis.bias_instability.tau_s < 1.4 * tau_star  # a flat minimum
            assert axis.bias_instability.tau_s < axis.random_walk.tau_lo_s  # type: ignore[union-attr]
            b_err.append(axis.bias_instability.value * FLICKER_FLOOR / sigma_min - 1.0)
        assert np.all(np.abs(b_err) < 4 * spread_b), (s.sensor, b_err, spread_b)
        assert abs(np.mean(b_err)) < 3 * spread_b / np.sqrt(3), (s.sensor, b_err, spread_b)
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
