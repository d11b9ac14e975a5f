"""Overlapping ADEV numerics: Stable32 tables, NIST nbs14, closed forms and a brute-force definition."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from mavtool.calib.allan import (
    default_taus,
    overlapping_adev,
    overlapping_adev_phase,
    overlapping_adev_segments,
)
from mavtool.calib.allan_ci import adev_interval


def edf_table5(n_phase: np.ndarray, m: np.ndarray, noise: str) -> np.ndarray:
    """Equivalent degrees of freedom of the overlapping ADEV, Howe's approximations of NIST SP1065
    Table 5 (Sec. 5.3), written out here: N phase points, averaging factor m."""
    n, m = np.asarray(n_phase, dtype=np.float64), np.asarray(m, dtype=np.float64)
    if noise == "white_pm":
        return (n + 1) * (n - 2 * m) / (2 * (n - m))
    if noise == "white_fm":
        return (3 * (n - 1) / (2 * m) - 2 * (n - 2) / n) * 4 * m**2 / (4 * m**2 + 5)
    if noise == "flicker_fm":
        return np.where(m == 1, 2 * (n - 2) ** 2 / (2.3 * n - 4.9), 5 * n**2 / (4 * m * (n + 3 * m)))
    assert noise == "rw_fm"
    return (n - 2) / m * ((n - 1) ** 2 - 3 * m * (n - 1) + 4 * m**2) / (n - 3) ** 2


def brute_oadev(y: np.ndarray, rate: float, m: int) -> tuple[float, int]:
    """Definition with m-sample averages of rate data (SP1065 Eq. 10 with overlapping starts), no cumsum."""
    n = y.size
    k = n - 2 * m + 1
    first = np.array([y[j : j + m].mean() for j in range(k)])  # a loop over windows: the plain definition
    second = np.array([y[j + m : j + 2 * m].mean() for j in range(k)])
    return float(np.sqrt(0.5 * np.mean((second - first) ** 2))), k


# ------------------------------------------------------------------ no shared data needed
def test_matches_brute_force_definition_rate_and_phase() -> None:
    rng = np.random.default_rng(7)
    y = rng.standard_normal(3001) * 0.3 + np.cumsum(rng.standard_normal(3001)) * 0.01 + 5.0
    rate = 200.0
    ms = np.array([1, 2, 3, 7, 50, 333, 750, 1000])
    taus, adev, counts = overlapping_adev(y, rate, ms / rate)
    assert np.array_equal(np.round(taus * rate).astype(int), ms)
    for j, m in enumerate(ms):
        ref, k = brute_oadev(y, rate, int(m))
        assert counts[j] == k == y.size + 1 - 2 * m
        assert adev[j] == pytest.approx(ref, rel=1e-11)
    # phase entry point on the integrated series gives the same numbers
    x = np.concatenate([[0.0], np.cumsum(y)]) / rate
    _t2, a2, c2 = overlapping_adev_phase(x, rate, ms / rate)
    np.testing.assert_allclose(a2, adev, rtol=1e-9)
    assert np.array_equal(c2, counts)


def test_multi_axis_equals_per_axis_and_long_m_path() -> None:
    rng = np.random.default_rng(3)
    y = rng.standard_normal((280_010, 3)) * [1.0, 2.0, 0.5]
    taus = np.array([1, 10, 1000, 140_000, 140_005]) / 100.0  # m > chunk exercises the 3-window branch
    _t, a, c = overlapping_adev(y, 100.0, taus)
    assert a.shape == (5, 3)
    for k in range(3):
        _, ak, ck = overlapping_adev(y[:, k], 100.0, taus)
        np.testing.assert_allclose(a[:, k], ak, rtol=1e-13)
        assert np.array_equal(ck, c)
    ref, n_terms = brute_oadev(y[:, 1], 100.0, 140_000)
    assert a[3, 1] == pytest.approx(ref, rel=1e-9)
    assert n_terms == c[3] == 280_011 - 2 * 140_000
    assert c[4] == 1


def test_white_noise_closed_form() -> None:
    """Rate white noise of std s: E[sigma^2(m tau0)] = s^2 / m, so ADEV = s / sqrt(m) (within its edf)."""
    rng = np.random.default_rng(11)
    s, rate, n = 0.02, 250.0, 2_000_000
    y = rng.standard_normal(n) * s
    taus, adev, counts = overlapping_adev(y, rate, np.array([1, 4, 25, 100, 1000]) / rate)
    m = np.round(taus * rate)
    expected = s / np.sqrt(m)
    # sigma_hat^2 edf / sigma^2 ~ chi2(edf): the relative std of sigma_hat is ~ 1 / sqrt(2 edf)
    edf = edf_table5(counts + 2 * m, m, "white_fm")
    rel_sigma = 1.0 / np.sqrt(2 * edf)
    assert np.all(np.abs(adev / expected - 1) < 4 * rel_sigma)
    # the noise density reading: N = s / sqrt(rate) equals ADEV at tau = 1 s of the -1/2 line
    assert np.all(np.abs(adev * np.sqrt(taus) / (s / np.sqrt(rate)) - 1) < 4 * rel_sigma)


def test_linear_drift_closed_form() -> None:
    """y = D t (linear frequency drift): sigma(tau) = D tau / sqrt(2) exactly."""
    rate, drift = 100.0, 3e-3
    y = drift * np.arange(20_000) / rate
    taus, adev, _ = overlapping_adev(y, rate, np.array([0.01, 0.5, 3.0, 40.0]))
    np.testing.assert_allclose(adev, drift * taus / np.sqrt(2), rtol=1e-9)


def test_segments_pool_terms_without_spanning_gaps() -> None:
    rng = np.random.default_rng(5)
    a, b = rng.standard_normal(5000), rng.standard_normal(3000) + 100.0  # a jump: never differenced
    taus = np.array([1, 10, 100, 1400]) / 10.0
    _t, adev, counts = overlapping_adev_segments([a, b], 10.0, taus)
    for j, m in enumerate([1, 10, 100, 1400]):
        parts = [(brute_oadev(s, 10.0, m)) for s in (a, b) if s.size + 1 - 2 * m >= 1]
        sq = sum(v**2 * k for v, k in parts)
        k = sum(k for _, k in parts)
        assert counts[j] == k
        assert adev[j] == pytest.approx(np.sqrt(sq / k), rel=1e-11)
    assert counts[3] == 5001 - 2800 + 3001 - 2800


def test_default_taus_and_errors() -> None:
    taus = default_taus(3_600_000, 250.0, per_decade=16)
    assert taus[0] == pytest.approx(1 / 250.0)
    assert taus[-1] == pytest.approx(900_000 / 250.0)  # T/4
    steps = np.diff(np.log10(taus))[taus[:-1] * 250.0 >= 20]  # above m = 20 integer rounding is negligible
    assert steps.max() < 1 / 16 + 0.01
    assert len(taus) == pytest.approx(16 * np.log10(900_000), abs=12)
    with pytest.raises(ValueError, match="NaN"):
        overlapping_adev(np.array([1.0, np.nan, 2.0, 3.0]), 1.0, [1.0])
    with pytest.raises(ValueError, match="no averaging time"):
        overlapping_adev(np.ones(4), 1.0, [10.0])


# ------------------------------------------------------------------ reference tables
def _table(path: Path) -> np.ndarray:
    rows = [ln.split() for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    return np.array(rows, dtype=np.float64)


def _values(path: Path) -> np.ndarray:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt") as fh:
        return np.array([float(ln.split()[0]) for ln in fh if ln.strip() and not ln.startswith("#")])


STABLE32 = [
    ("phasedat/PHASE.DAT", "phasedat/phase_dat_oadev.txt"),
    ("phasedat/PHASE.DAT", "phasedat/phase_dat_oadev_octave.txt"),
    ("Cs5071A/5071A_phase.txt.gz", "Cs5071A/oadev_all.txt"),
    ("Cs5071A/5071A_phase.txt.gz", "Cs5071A/oadev_decade.txt"),
    ("gps/gps_1pps_phase_data.txt.gz", "gps/stable32_OADEV_octave.txt"),
    ("Keysight53230A_ti_noise_floor/tic_phase.txt", "Keysight53230A_ti_noise_floor/tic_oadev.txt"),
]


@pytest.mark.parametrize(("phase_file", "table_file"), STABLE32, ids=[t for _, t in STABLE32])
def test_stable32_oadev_tables(shared_data: Path, phase_file: str, table_file: str) -> None:
    base = shared_data / "allan" / "allantools"
    x = _values(base / phase_file)
    tab = _table(base / table_file)
    af, n_terms, sigma = tab[:, 0], tab[:, 2].astype(np.int64), tab[:, 5]
    taus, adev, counts = overlapping_adev_phase(x, 1.0, af)
    assert np.array_equal(np.round(taus).astype(np.int64), af.astype(np.int64))
    assert np.array_equal(counts, n_terms)
    np.testing.assert_allclose(adev, sigma, rtol=1e-4)


def _nbs14(shared_data: Path) -> dict:
    return json.loads((shared_data / "allan" / "nbs14" / "nbs14_reference.json").read_text())


def test_nbs14_1000_point(shared_data: Path) -> None:
    ref = _nbs14(shared_data)["nbs14_1000point"]
    n = np.empty(1000, dtype=np.int64)
    n[0] = 1234567890
    for i in range(999):  # the LCG itself is sequential (1000 steps, not samples of a signal)
        n[i + 1] = (16807 * int(n[i])) % 2147483647
    assert n[1:4].tolist() == [395529916, 1209410747, 633705974]
    y = n / 2147483647.0
    _taus, adev, _ = overlapping_adev(y, 1.0, ref["taus"])
    np.testing.assert_allclose(adev, ref["devs"]["oadev"], rtol=1e-6)
    x = np.concatenate([[0.0], np.cumsum(y - y.mean())])
    _, adev_x, _ = overlapping_adev_phase(x, 1.0, ref["taus"])
    np.testing.assert_allclose(adev_x, ref["devs"]["oadev"], rtol=1e-6)


def test_nbs14_10_point(shared_data: Path) -> None:
    ref = _nbs14(shared_data)["nbs14_10point"]
    _, a_phase, _ = overlapping_adev_phase(np.array(ref["phase"]), 1.0, ref["taus"])
    _, a_freq, _ = overlapping_adev(np.array(ref["frequency"]), 1.0, ref["taus"])
    np.testing.assert_allclose(a_phase, ref["devs"]["oadev"], rtol=1e-6)
    np.testing.assert_allclose(a_freq, ref["devs"]["oadev"], rtol=1e-6)


def test_many_segments_mask_equals_pooling_each_piece() -> None:
    rng = np.random.default_rng(21)
    lengths = rng.integers(1, 400, size=300)
    pieces = [rng.standard_normal((int(n), 2)) + rng.standard_normal(2) * 50 for n in lengths]
    taus = np.array([1, 2, 5, 17, 60, 150]) / 50.0
    _, adev, counts = overlapping_adev_segments(pieces, 50.0, taus)
    sq = np.zeros((taus.size, 2))
    cnt = np.zeros(taus.size, dtype=np.int64)
    for p in pieces:
        for j, m in enumerate([1, 2, 5, 17, 60, 150]):
            if p.shape[0] + 1 - 2 * m >= 1:
                _, a, c = overlapping_adev(p, 50.0, [m / 50.0])
                sq[j] += a[0] ** 2 * c[0]
                cnt[j] += c[0]
    assert np.array_equal(counts, cnt)
    np.testing.assert_allclose(adev, np.sqrt(sq / cnt[:, None]), rtol=1e-10)


# ------------------------------------------------------------------ confidence intervals
@pytest.mark.parametrize(("slope", "noise"), [(-1.0, "white_pm"), (-0.45, "white_fm"), (0.05, "flicker_fm"), (0.5, "rw_fm")])
def test_adev_interval_is_the_chi_square_interval_of_table5(slope: float, noise: str) -> None:
    """sigma sqrt(edf / chi2_{(1+p)/2}) .. sigma sqrt(edf / chi2_{(1-p)/2}), noise type from the slope."""
    from scipy.stats import chi2

    n = np.array([1001.0, 20_000.0, 20_000.0, 556_990.0])
    m = np.array([1.0, 16.0, 512.0, 40_000.0])
    sigma = np.array([0.3, 2e-3, 5e-4, 7e-9])
    for p in (0.683, 0.95):
        ci = adev_interval(sigma, m, n, np.full(4, slope), confidence=p)
        edf = edf_table5(n, m, noise)
        np.testing.assert_allclose(ci.edf, edf, rtol=1e-12)
        np.testing.assert_allclose(ci.lower, sigma * np.sqrt(edf / chi2.ppf((1 + p) / 2, edf)), rtol=1e-12)
        np.testing.assert_allclose(ci.upper, sigma * np.sqrt(edf / chi2.ppf((1 - p) / 2, edf)), rtol=1e-12)
        assert np.all(ci.lower < sigma) and np.all(sigma < ci.upper)


def test_adev_interval_covers_white_noise_at_its_confidence() -> None:
    """2000 seeded white-noise series: the 68.3 % interval holds the true ADEV s / sqrt(m) in
    68.3 % of them, within 4 binomial standard deviations."""
    rng = np.random.default_rng(1065)
    reps, n, s = 2000, 4000, 1.5
    y = rng.standard_normal((n, reps)) * s
    ms = np.array([1, 10, 100])
    _t, adev, counts = overlapping_adev(y, 1.0, ms.astype(np.float64))
    for j, m in enumerate(ms):
        ci = adev_interval(adev[j], m, counts[j] + 2 * m, np.full(reps, -0.5))
        covered = np.mean((ci.lower <= s / np.sqrt(m)) & (s / np.sqrt(m) <= ci.upper))
        assert abs(covered - 0.683) < 4 * np.sqrt(0.683 * 0.317 / reps)


#: Stable32 tables with 68.3 % confidence bounds (Min / Max Sigma) and Stable32's noise identification
STABLE32_CI = [
    ("ocxo/oadev_octave.txt", 19_983),
    ("phasedat/phase_dat_oadev_octave.txt", 1001),
    ("Cs5071A/oadev_decade.txt", 556_990),
    ("gps/stable32_OADEV_octave.txt", 241_218),
    ("pink_frequency/s32_oadev_octave.txt", 10_001),
    ("Keysight53230A_ti_noise_floor/tic_oadev.txt", 55_688),
]


@pytest.mark.parametrize(("table_file", "n_phase"), STABLE32_CI, ids=[t for t, _ in STABLE32_CI])
def test_adev_interval_matches_stable32_bounds(shared_data: Path, table_file: str, n_phase: int) -> None:
    """Stable32's Min / Max Sigma at its own noise exponent alpha (2 white PM, 0 white FM, -1 flicker
    FM, -2 random-walk FM; slope mu = -(alpha + 1) / 2): within 1 %. Flicker PM (alpha 1) has the
    slope of white PM, which the interval cannot tell apart: those rows are left out."""
    tab = _table(shared_data / "allan" / "allantools" / table_file)
    tab = tab[tab[:, 3] != 1]
    af, alpha, lo, sigma, hi = tab[:, 0], tab[:, 3], tab[:, 4], tab[:, 5], tab[:, 6]
    ci = adev_interval(sigma, af, np.full(af.size, float(n_phase)), -(alpha + 1) / 2)
    np.testing.assert_allclose(ci.lower, lo, rtol=0.01)
    np.testing.assert_allclose(ci.upper, hi, rtol=0.01)
