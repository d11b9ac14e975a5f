"""IMU input for ``mavtool allan``: csv/npz/log readers, stamp checks, held samples, CLI outputs."""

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
from mavtool.io.imu import ImuSeries, ImuStreams, read_imu, read_imu_log
from mavtool.io.imu_checks import remove_duplicates

T0 = 1_700_000_000_000_000_000
KALIBR_KEYS = {
    "accelerometer_noise_density",
    "accelerometer_random_walk",
    "gyroscope_noise_density",
    "gyroscope_random_walk",
    "rostopic",
    "update_rate",
}


def white(rng: np.random.Generator, n: int, rate: float, density: float, offset: float = 0.0) -> np.ndarray:
    return rng.standard_normal((n, 3)) * density * np.sqrt(rate) + offset


def imu_values(accel: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """(n, 37) float64 fields of sensor_msgs/Imu in definition order."""
    n = accel.shape[0]
    v = np.zeros((n, 37))
    v[:, 3] = 1.0  # orientation w
    v[:, 13:16] = gyro
    v[:, 25:28] = accel
    return v


def write_table(path: Path, t_ns: np.ndarray, a: np.ndarray, g: np.ndarray) -> None:
    if path.suffix == ".npz":
        np.savez(path, t_ns=t_ns, accel=a, gyro=g)
    else:
        rows = np.column_stack([t_ns * 1e-9, a, g])
        np.savetxt(path, rows, delimiter=",", header="t,ax,ay,az,gx,gy,gz", comments="", fmt="%.17g")


@pytest.fixture(scope="module")
def table_data() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    n, rate = 60_000, 200.0
    t = T0 + np.arange(n, dtype=np.int64) * 5_000_000
    return t, white(rng, n, rate, 1.3e-3, 9.81), white(rng, n, rate, 1.1e-4)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_table_inputs(tmp_path: Path, table_data: tuple, suffix: str) -> None:
    t, a, g = table_data
    p = tmp_path / f"imu{suffix}"
    write_table(p, t, a, g)
    s = read_imu(p)
    assert s.accel.values.shape == (t.size, 3) and s.gyro.values.shape == (t.size, 3)
    np.testing.assert_allclose(s.accel.values, a, rtol=1e-15)
    np.testing.assert_allclose(s.gyro.values, g, rtol=1e-15)
    assert np.max(np.abs(s.accel.t_ns - t)) <= 1_000  # csv seconds: float64 at epoch ~ 0.2 us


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


def test_united_copy_topic_held_samples_removed() -> None:
    """realsense-ros unite_imu_method=copy: accel 250 Hz + gyro 400 Hz published at every sample of either."""
    rng = np.random.default_rng(4)
    ta = T0 + np.arange(2500, dtype=np.int64) * 4_000_000 + 1_000_000
    tg = T0 + np.arange(4000, dtype=np.int64) * 2_500_000
    va, vg = white(rng, ta.size, 250.0, 1e-3, 9.8), white(rng, tg.size, 400.0, 1e-4)
    tu = np.union1d(ta, tg)
    ia = np.searchsorted(ta, tu, side="right") - 1
    ig = np.searchsorted(tg, tu, side="right") - 1
    ok = (ia >= 0) & (ig >= 0)
    tu, ia, ig = tu[ok], ia[ok], ig[ok]
    accel = remove_duplicates(ImuSeries("accel", "/camera/imu", tu, va[ia]), "f", 0.2)
    gyro = remove_duplicates(ImuSeries("gyro", "/camera/imu", tu, vg[ig]), "f", 0.2)
    # each value at its own sample stamp; the first united row (possibly stale) is dropped
    assert np.array_equal(accel.t_ns, ta[ia[0] + 1 :]) and np.array_equal(accel.values, va[ia[0] + 1 :])
    assert np.array_equal(gyro.t_ns, tg[ig[0] + 1 :]) and np.array_equal(gyro.values, vg[ig[0] + 1 :])
    assert accel.held_removed == tu.size - accel.t_ns.size
    # a normal stream with a few equal rows keeps them (they are real samples)
    v = white(rng, 1000, 100.0, 1e-3)
    v[10] = v[9]
    kept = remove_duplicates(ImuSeries("accel", None, T0 + np.arange(1000) * 10_000_000, v), "f", 0.2)
    assert kept.values.shape[0] == 1000 and kept.held_removed == 0


def _write_log(path: Path, fmt: str, united: bool, n_a: int = 3000, n_g: int = 4800) -> tuple:
    from mavtool.io.writer import LogWriter

    rng = np.random.default_rng(8)
    ta = T0 + np.arange(n_a, dtype=np.int64) * 4_000_000
    tg = T0 + np.arange(n_g, dtype=np.int64) * 2_500_000 + 700_000
    va, vg = white(rng, n_a, 250.0, 1.3e-3, 9.81), white(rng, n_g, 400.0, 1.1e-4)
    w = LogWriter(path, fmt)  # type: ignore[arg-type]
    if united:
        tu = np.union1d(ta, tg)
        tu = tu[tu >= max(ta[0], tg[0])]  # realsense-ros publishes once both sensors have a sample
        ia = np.searchsorted(ta, tu, side="right") - 1
        ig = np.searchsorted(tg, tu, side="right") - 1
        w.add_topic("/camera/imu", "sensor_msgs/msg/Imu")
        w.write_fixed_batch("/camera/imu", tu, tu, "camera_imu_optical_frame", imu_values(va[ia], vg[ig]))
    else:
        w.add_topic("/camera/accel/sample", "sensor_msgs/msg/Imu")
        w.add_topic("/camera/gyro/sample", "sensor_msgs/msg/Imu")
        w.write_fixed_batch("/camera/accel/sample", ta, ta, "camera_accel_optical_frame",
                            imu_values(va, np.zeros_like(va)))
        w.write_fixed_batch("/camera/gyro/sample", tg, tg, "camera_gyro_optical_frame", imu_values(np.zeros_like(vg), vg))
    w.close()
    return ta, va, tg, vg


@pytest.mark.parametrize("fmt", ["mcap", "ros1", "ros2"])
def test_log_fast_path_equals_generic_decode(tmp_path: Path, fmt: str) -> None:
    path = tmp_path / ("imu.bag" if fmt == "ros1" else "imu.mcap" if fmt == "mcap" else "imu_bag")
    ta, va, tg, vg = _write_log(path, fmt, united=False)
    fast = read_imu(path)
    assert fast.accel.topic == "/camera/accel/sample" and fast.gyro.topic == "/camera/gyro/sample"
    assert np.array_equal(fast.accel.t_ns, ta) and np.array_equal(fast.accel.values, va)
    assert np.array_equal(fast.gyro.t_ns, tg) and np.array_equal(fast.gyro.values, vg)
    slow = read_imu_log(path, fast=False)  # every message through Message.decode()
    for a, b in ((fast.accel, slow.accel), (fast.gyro, slow.gyro)):
        assert np.array_equal(a.t_ns, b.t_ns) and np.array_equal(a.values, b.values)


def test_cli_on_united_log(tmp_path: Path) -> None:
    path = tmp_path / "united.mcap"
    _ta, _va, _tg, _vg = _write_log(path, "mcap", united=True, n_a=25_000, n_g=40_000)  # 100 s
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
    _write_log(path, "mcap", united=False, n_a=500, n_g=800)
    res = CliRunner().invoke(cli, ["allan", str(path), "--imu-topic", "/nope"])
    assert res.exit_code == 3 and "/nope" in res.output and "no such topic" in res.output


def test_euroc_csv(shared_data: Path) -> None:
    p = shared_data / "euroc" / "V1_01_easy_micro" / "mav0" / "imu0" / "data.csv"
    if not p.is_file():
        pytest.skip("EuRoC micro IMU csv absent")
    s = read_imu(p)
    assert s.accel.values.shape[0] > 1000
    assert np.linalg.norm(s.accel.values.mean(axis=0)) == pytest.approx(9.81, abs=0.3)  # standing still
    rep = check_stamps(s.accel.t_ns, str(p), None)
    assert rep.rate_hz == pytest.approx(200.0, rel=0.01)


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
