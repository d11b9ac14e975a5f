"""io.euroc on a EuRoC ASL folder written here (exact values) and on the real excerpts in ../shared."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mavtool.errors import BadInput
from mavtool.io.euroc import is_euroc_folder, read_euroc

CAM_YAML = """%YAML:1.0
sensor_type: camera
T_BS:
  cols: 4
  rows: 4
  data: [0.0, -1.0, 0.0, 0.1,
         1.0, 0.0, 0.0, -0.05,
         0.0, 0.0, 1.0, 0.02,
         0.0, 0.0, 0.0, 1.0]
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.6, 457.3, 367.2, 248.4]
distortion_model: radial-tangential
distortion_coefficients: [-0.28, 0.07, 0.0002, 1.8e-05]
"""
IMU_YAML = """%YAML:1.0
T_BS:
  cols: 4
  rows: 4
  data: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]
rate_hz: 200
gyroscope_noise_density: 1.6968e-04
gyroscope_random_walk: 1.9393e-05
accelerometer_noise_density: 2.0000e-3
accelerometer_random_walk: 3.0000e-3
"""
T0 = 1403715273262142976  # a 19-digit stamp: float64 would round it


def make_folder(root: Path, n_img: int = 4, n_imu: int = 20) -> Path:
    mav0 = root / "mav0"
    for cam in ("cam0", "cam1"):
        (mav0 / cam / "data").mkdir(parents=True)
        (mav0 / cam / "sensor.yaml").write_text(CAM_YAML)
        rows = ["#timestamp [ns],filename"]
        for k in range(n_img):
            t = T0 + k * 50_000_000 + (1 if cam == "cam1" and k == 2 else 0)  # one unpaired stamp
            rows.append(f"{t},{t}.png")
            (mav0 / cam / "data" / f"{t}.png").write_bytes(b"")
        (mav0 / cam / "data.csv").write_text("\n".join(rows) + "\n")
    (mav0 / "imu0").mkdir()
    (mav0 / "imu0" / "sensor.yaml").write_text(IMU_YAML)
    k = np.arange(n_imu)
    rows = ["#timestamp [ns],w_x,w_y,w_z,a_x,a_y,a_z"] + [
        f"{T0 + i * 5_000_000},{0.01 * i},{-0.02},{0.5},{9.81},{0.1 * i},{-0.3}" for i in k]
    (mav0 / "imu0" / "data.csv").write_text("\n".join(rows) + "\n")
    (mav0 / "state_groundtruth_estimate0").mkdir()
    rows = ["#timestamp, p..., q..., v..., bw..., ba..."] + [
        f"{T0 + i * 5_000_000},{i},{2.0},{3.0},0.5,0.5,0.5,0.5,0.1,0.2,0.3,-0.002,0.02,0.07,-0.02,0.06,0.03" for i in range(5)]
    (mav0 / "state_groundtruth_estimate0" / "data.csv").write_text("\n".join(rows) + "\n")
    return root


def test_reads_every_part_exactly(tmp_path: Path) -> None:
    f = read_euroc(make_folder(tmp_path))
    assert is_euroc_folder(tmp_path) and is_euroc_folder(tmp_path / "mav0") and not is_euroc_folder(tmp_path / "mav0" / "cam0")
    c = f.cameras["cam0"]
    assert (c.width, c.height, c.rate_hz, c.distortion_model) == (752, 480, 20.0, "radial-tangential")
    assert np.array_equal(c.intrinsics, [458.6, 457.3, 367.2, 248.4])
    assert np.array_equal(c.distortion, [-0.28, 0.07, 0.0002, 1.8e-05])
    assert np.array_equal(c.T_B_S[:3, 3], [0.1, -0.05, 0.02]) and c.T_B_S[1, 0] == 1.0
    assert c.t_ns[0] == T0 and c.t_ns.dtype == np.int64 and c.files[0].name == f"{T0}.png"
    stamps, ia, ib = f.stereo_pairs()
    assert len(stamps) == 3 and np.array_equal(ia, [0, 1, 3]) and np.array_equal(ib, [0, 1, 3])
    assert f.imu.t_ns[-1] == T0 + 19 * 5_000_000
    assert np.allclose(f.imu.gyro[:, 0], 0.01 * np.arange(20)) and np.allclose(f.imu.accel[:, 1], 0.1 * np.arange(20))
    assert f.imu.noise["accelerometer_random_walk"] == 3e-3 and f.imu.rate_hz == 200.0
    assert f.truth is not None and f.truth.b_g is not None and f.truth.b_a is not None and f.truth.v is not None
    assert np.allclose(f.truth.p[:, 0], np.arange(5)) and np.allclose(f.truth.q_wxyz, 0.5)
    assert np.allclose(f.truth.b_g[0], [-0.002, 0.02, 0.07]) and np.allclose(f.truth.b_a[0], [-0.02, 0.06, 0.03])


def _edit(path: Path, old: str, new: str) -> None:
    path.write_text(path.read_text().replace(old, new, 1))


@pytest.mark.parametrize(
    ("damage", "where", "message"),
    [
        (lambda m: (m / "cam0" / "sensor.yaml").unlink(), "cam0/sensor.yaml", "no such file"),
        (lambda m: _edit(m / "cam0" / "sensor.yaml", "radial-tangential", "fov"), "cam0/sensor.yaml", "distortion_model"),
        (lambda m: _edit(m / "cam0" / "sensor.yaml", "[458.6, 457.3, 367.2, 248.4]", "[458.6, 457.3]"), "cam0/sensor.yaml",
         "intrinsics must be 4"),
        (lambda m: _edit(m / "cam0" / "sensor.yaml", "data: [0.0, -1.0", "data: [0.0, -2.0"), "cam0/sensor.yaml",
         "not a rigid transform"),
        (lambda m: _edit(m / "imu0" / "data.csv", f"{T0 + 5_000_000},", f"{T0 - 5},"), "imu0/data.csv", "do not increase"),
        (lambda m: _edit(m / "imu0" / "data.csv", ",0.5,", ",nan,"), "imu0/data.csv", "NaN or infinite value in data row 1"),
        (lambda m: next((m / "cam1" / "data").iterdir()).unlink(), "cam1/data/", "is missing"),
        (lambda m: (m / "imu0" / "data.csv").write_text("#header\n"), "imu0/data.csv", "no rows"),
    ],
)
def test_bad_folders_name_the_file_and_the_problem(tmp_path: Path, damage, where: str, message: str) -> None:  # type: ignore[no-untyped-def]
    root = make_folder(tmp_path)
    damage(root / "mav0")
    with pytest.raises(BadInput) as e:
        read_euroc(root)
    assert where in str(e.value) and message in str(e.value), str(e.value)


def test_not_a_euroc_folder(tmp_path: Path) -> None:
    with pytest.raises(BadInput, match="not a EuRoC ASL folder"):
        read_euroc(tmp_path)


def test_real_excerpts(shared_data: Path) -> None:
    still = read_euroc(shared_data / "euroc" / "V1_01_easy_micro")
    cam0, cam1 = still.cameras["cam0"], still.cameras["cam1"]
    # EuRoC's published VI-sensor calibration (cam0 MT9M034, 752x480 at 20 Hz)
    assert np.array_equal(cam0.intrinsics, [458.654, 457.296, 367.215, 248.375])
    assert (cam0.width, cam0.height, cam0.rate_hz) == (752, 480, 20.0)
    assert len(still.stereo_pairs()[0]) == len(cam0.files) == len(cam1.files) == 95
    assert len(still.imu.t_ns) == 4001 and still.imu.noise["gyroscope_noise_density"] == 1.6968e-04
    assert still.truth is not None and still.truth.b_g is not None and len(still.truth.t_ns) == 401
    flight = read_euroc(shared_data / "euroc" / "V1_02_imu_gt_40s")
    assert flight.cameras == {} and flight.imu.rate_hz == 200.0 and np.array_equal(flight.imu.T_B_S, np.eye(4))
    assert flight.truth is not None and len(flight.truth.t_ns) == 3340
