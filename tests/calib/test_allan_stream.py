"""``mavtool allan`` on IMU inputs: the Allan stamp policy, bad inputs, CLI outputs (reading IMU: tests/io/test_imu.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner

from mavtool.calib.allan_checks import check_stamps
from mavtool.cli import cli
from mavtool.errors import BadInput
from mavtool.io.imu import ImuSeries, ImuStreams
from tests.io.test_imu import T0, white, write_log, write_table

KALIBR_KEYS = {
    "accelerometer_noise_density",
    "accelerometer_random_walk",
    "gyroscope_noise_density",
    "gyroscope_random_walk",
    "rostopic",
    "update_rate",
}


@pytest.fixture(scope="module")
def table_data() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    n, rate = 60_000, 200.0
    t = T0 + np.arange(n, dtype=np.int64) * 5_000_000
    return t, white(rng, n, rate, 1.3e-3, 9.81), white(rng, n, rate, 1.1e-4)


def test_stamp_checks() -> None:
    t = T0 + np.arange(1000, dtype=np.int64) * 4_000_000
    rep = check_stamps(t, "f", "/imu")
    assert rep.rate_hz == pytest.approx(250.0) and rep.n_gaps == 0 and len(rep.segments) == 1
    back = t.copy()
    back[500] = back[498]
    with pytest.raises(BadInput, match="time goes backwards at sample 500"):
        check_stamps(back, "f", "/imu")
    gap = np.concatenate([t[:400], t[403:]])  # three samples dropped
    rep = check_stamps(gap, "f", "/imu")
    assert rep.n_gaps == 1 and rep.dropped_samples == 3
    assert rep.segments == ((0, 400), (400, 997))
    assert rep.largest_gap_s == pytest.approx(0.016)
    with pytest.raises(BadInput, match=r"1 gap\(s\).*refusing") as exc:
        check_stamps(gap, "f", "/imu", gaps="refuse")
    assert str(exc.value).endswith("; use gaps= split to pool the gap-free segments")
    with pytest.raises(BadInput, match="too short"):
        check_stamps(t[:2], "f", "/imu")


def test_cli_on_united_log(tmp_path: Path) -> None:
    path = tmp_path / "united.mcap"
    _ta, _va, _tg, _vg = write_log(path, "mcap", united=True, n_a=25_000, n_g=40_000)  # 100 s
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["allan", str(path), "--out", str(out), "--json", str(out / "a.json"), "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "accelerometer_noise_density" in res.output and "Discrete-time sigmas" in res.output
    doc = json.loads((out / "a.json").read_text())
    assert doc["united_topic"] == "/camera/imu"
    assert doc["accel"]["rate_hz"] == pytest.approx(250.0, rel=1e-6)  # held copies removed
    assert doc["gyro"]["rate_hz"] == pytest.approx(400.0, rel=1e-6)
    assert doc["accel"]["held_samples_removed"] > 0
    for sensor, dens in (("accel", 1.3e-3), ("gyro", 1.1e-4)):
        for ax in "xyz":
            wn = doc[sensor]["axes"][ax]["white_noise_density"]
            assert wn["value"] == pytest.approx(dens, rel=0.05)
            assert set(wn) >= {"value", "uncertainty", "fit_tau_range"}
            assert doc[sensor]["axes"][ax]["random_walk"] is None  # white noise only, 100 s
            assert doc[sensor]["axes"][ax]["random_walk_needed_log_s"] > 100
    kal = yaml.safe_load((out / "imu.yaml").read_text())
    assert set(kal) == KALIBR_KEYS
    assert kal["rostopic"] == "/camera/imu" and kal["update_rate"] == pytest.approx(650.0, rel=1e-3)
    assert kal["accelerometer_random_walk"] is None
    assert kal["gyroscope_noise_density"] == pytest.approx(doc["gyro"]["combined"]["white_noise_density"]["value"])
    for s in ("accel", "gyro"):
        assert (out / f"allan_{s}.png").stat().st_size > 10_000
        head = (out / f"allan_{s}.csv").read_text().splitlines()[1]
        assert head.startswith("tau_s,n_terms,adev_x,")


def test_cli_bad_inputs(tmp_path: Path, table_data: tuple) -> None:
    t, a, g = table_data
    runner = CliRunner()
    nan = a.copy()
    nan[123, 1] = np.nan
    write_table(tmp_path / "nan.npz", t, nan, g)
    res = runner.invoke(cli, ["allan", str(tmp_path / "nan.npz")])
    assert res.exit_code == 3 and "accel sample 123" in res.output and "NaN" in res.output
    back = t.copy()
    back[10] -= 20_000_000
    write_table(tmp_path / "back.npz", back, a, g)
    res = runner.invoke(cli, ["allan", str(tmp_path / "back.npz")])
    assert res.exit_code == 3 and "goes backwards" in res.output
    gap = np.concatenate([t[:30_000], t[30_000:] + 2_000_000_000])
    write_table(tmp_path / "gap.npz", gap, a, g)
    res = runner.invoke(cli, ["allan", str(tmp_path / "gap.npz"), "--gaps", "refuse"])
    assert res.exit_code == 3 and "refusing to average over them; use --gaps split" in res.output
    res = runner.invoke(cli, ["allan", str(tmp_path / "gap.npz"), "--json", str(tmp_path / "g.json")])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "g.json").read_text())["accel"]["stamp_checks"]["n_segments"] == 2
    write_table(tmp_path / "short.npz", t[:5], a[:5], g[:5])
    res = runner.invoke(cli, ["allan", str(tmp_path / "short.npz")])
    assert res.exit_code == 3 and "too short" in res.output
    (tmp_path / "bad.csv").write_text("time,foo\n1,2\n")
    res = runner.invoke(cli, ["allan", str(tmp_path / "bad.csv")])
    assert res.exit_code == 3 and "header must name" in res.output


def test_cli_missing_or_wrong_topic(tmp_path: Path) -> None:
    path = tmp_path / "imu.mcap"
    write_log(path, "mcap", united=False, n_a=500, n_g=800)
    res = CliRunner().invoke(cli, ["allan", str(path), "--imu-topic", "/nope"])
    assert res.exit_code == 3 and "/nope" in res.output and "no such topic" in res.output


def test_quantised_sensor_topic_keeps_its_repeats() -> None:
    """Exact repeats on a sensor's own topic are real (coarse quantisation), never 'held' copies."""
    from mavtool.calib.allan_analysis import analyse_streams

    rng = np.random.default_rng(2)
    n = 20_000
    t = T0 + np.arange(n, dtype=np.int64) * 5_000_000
    coarse = np.round(rng.standard_normal((n, 3)) * 0.4) * 0.05  # ~30 % of rows repeat the previous one
    assert np.mean(np.all(coarse[1:] == coarse[:-1], axis=1)) > 0.2
    s = ImuStreams("f", ImuSeries("accel", "/camera/accel/sample", t, coarse),
                   ImuSeries("gyro", "/camera/gyro/sample", t, coarse * 0.01), None)
    r = analyse_streams(s)
    assert r.accel.stamps.n_samples == n and r.accel.held_removed == 0
