"""Reading IMU: tables, logs (fast block decoding = generic decoding), held samples of united topics,
and io.imu.choose_topics on a fake topic index (topics by role, hints naming read_imu's parameters)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mavtool.errors import BadInput
from mavtool.io.imu import ImuSeries, choose_topics, read_imu, read_imu_log
from mavtool.io.imu_checks import remove_duplicates, stamp_report
from tests.io.test_roles import FakeLog, Info

T0 = 1_700_000_000_000_000_000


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


def write_log(path: Path, fmt: str, united: bool, n_a: int = 3000, n_g: int = 4800) -> tuple:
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


@pytest.mark.parametrize("fmt", ["mcap", "ros1", "ros2"])
def test_log_fast_path_equals_generic_decode(tmp_path: Path, fmt: str) -> None:
    path = tmp_path / ("imu.bag" if fmt == "ros1" else "imu.mcap" if fmt == "mcap" else "imu_bag")
    ta, va, tg, vg = write_log(path, fmt, united=False)
    fast = read_imu(path)
    assert fast.accel.topic == "/camera/accel/sample" and fast.gyro.topic == "/camera/gyro/sample"
    assert np.array_equal(fast.accel.t_ns, ta) and np.array_equal(fast.accel.values, va)
    assert np.array_equal(fast.gyro.t_ns, tg) and np.array_equal(fast.gyro.values, vg)
    slow = read_imu_log(path, fast=False)  # every message through Message.decode()
    for a, b in ((fast.accel, slow.accel), (fast.gyro, slow.gyro)):
        assert np.array_equal(a.t_ns, b.t_ns) and np.array_equal(a.values, b.values)


def test_euroc_csv(shared_data: Path) -> None:
    p = shared_data / "euroc" / "V1_01_easy_micro" / "mav0" / "imu0" / "data.csv"
    if not p.is_file():
        pytest.skip("EuRoC micro IMU csv absent")
    s = read_imu(p)
    assert s.accel.values.shape[0] > 1000
    assert np.linalg.norm(s.accel.values.mean(axis=0)) == pytest.approx(9.81, abs=0.3)  # standing still
    rep = stamp_report(s.accel.t_ns, str(p), None)
    assert rep.rate_hz == pytest.approx(200.0, rel=0.01)



IMU = "sensor_msgs/msg/Imu"


def test_separate_topics_found_by_role() -> None:
    log = FakeLog({"/camera/accel/sample": Info(IMU), "/camera/gyro/sample": Info(IMU), "/camera/imu": Info(IMU)})
    assert choose_topics(log, None, None, None) == ("/camera/accel/sample", "/camera/gyro/sample", None)
    assert choose_topics(log, None, None, "/camera/imu") == (None, None, "/camera/imu")


def test_one_united_topic_or_the_one_imu_topic() -> None:
    assert choose_topics(FakeLog({"/camera/imu": Info(IMU)}), None, None, None) == (None, None, "/camera/imu")
    # an accel topic alone: the gyro comes from the united topic
    log = FakeLog({"/camera/accel/sample": Info(IMU), "/imu": Info(IMU)})
    assert choose_topics(log, None, None, None) == ("/camera/accel/sample", None, "/imu")


def test_several_or_no_imu_topics_hint_the_parameters() -> None:
    log = FakeLog({"/a/imu": Info(IMU), "/b/imu": Info(IMU)})
    with pytest.raises(BadInput) as exc:
        choose_topics(log, None, None, None)
    assert exc.value.problem == "several IMU topics (/a/imu, /b/imu)"
    assert str(exc.value).endswith("; choose with imu_topic= or accel_topic=/gyro_topic=")
    with pytest.raises(BadInput) as exc:
        choose_topics(FakeLog({"/cmd": Info("geometry_msgs/msg/Twist")}), None, None, None)
    assert exc.value.problem == "no sensor_msgs/Imu topic in the log"
    spelt = exc.value.render(lambda name: "--" + name.replace("_", "-"))
    assert spelt == "fake.mcap: no sensor_msgs/Imu topic in the log; give --imu-topic or --accel-topic/--gyro-topic"


@pytest.mark.parametrize("param", ["accel_topic", "gyro_topic", "imu_topic"])
def test_given_topic_is_checked(param: str) -> None:
    log = FakeLog({"/camera/imu": Info(IMU), "/cmd": Info("geometry_msgs/msg/Twist"), "/empty/imu": Info(IMU, 0)})
    given = {"accel_topic": None, "gyro_topic": None, "imu_topic": None}
    for topic, problem in (("/nope", "no such topic"), ("/cmd", "is not a IMU type"), ("/empty/imu", "has no messages")):
        with pytest.raises(BadInput, match=problem) as exc:
            choose_topics(log, **{**given, param: topic})
        assert exc.value.topic == topic


def test_stamp_report() -> None:
    t = T0 + np.arange(1000, dtype=np.int64) * 4_000_000
    rep = stamp_report(t, "f", "/imu")
    assert rep.rate_hz == pytest.approx(250.0) and rep.n_gaps == 0 and rep.segments == ((0, 1000),)
    assert rep.duration_s == pytest.approx(3.996) and rep.jitter_rel < 1e-12
    gap = np.concatenate([t[:400], t[403:]])  # three samples dropped
    rep = stamp_report(gap, "f", "/imu", gap_factor=1.5)
    assert (rep.n_gaps, rep.dropped_samples, rep.segments) == (1, 3, ((0, 400), (400, 997)))
    assert rep.largest_gap_s == pytest.approx(0.016) and rep.largest_gap_at_s == pytest.approx(399 * 0.004)
    same = t.copy()
    same[7] = same[6]
    with pytest.raises(BadInput, match="time does not advance at sample 7"):
        stamp_report(same, "f", "/imu")
    with pytest.raises(BadInput, match="no interval"):
        stamp_report(t[:1], "f", "/imu")
