"""io.kalibr: camchain and imu.yaml files written here (exact values) and their bad-input cases."""

from __future__ import annotations

from pathlib import Path

import pytest

from mavtool.errors import BadInput
from mavtool.io.kalibr import read_camchain, read_imu_yaml

#: a camchain-imucam.yaml as kalibr_calibrate_imu_camera writes it (EuRoC V1 numbers)
CAMCHAIN = """cam0:
  T_cam_imu:
  - [0.0148655429818, 0.999557249008, -0.0257744366974, 0.065222909683]
  - [-0.999880929698, 0.0149672133247, 0.00375618835797, -0.0207054364]
  - [0.00414029679422, 0.025715529948, 0.999660727178, -0.00805460305]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
  timeshift_cam_imu: 0.0059
cam1:
  T_cam_imu:
  - [0.0125552670891, 0.999598781151, -0.0253898008918, -0.0446749365]
  - [-0.999755099723, 0.0130119051815, 0.0179005838253, -0.0200520395]
  - [0.0182237714554, 0.0251588363115, 0.999517347078, -0.00852240]
  - [0.0, 0.0, 0.0, 1.0]
  T_cn_cnm1:
  - [0.999997256477881, 0.002312067192424, 0.000376008102415, -0.110073808127187]
  - [-0.002317135723281, 0.999898048506644, 0.014089835846648, 0.000399121547014]
  - [-0.000343393120525, -0.014090668452714, 0.999900662637729, -0.000853702503357]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [0.1, -0.02, 0.003, -0.0004]
  distortion_model: equidistant
  intrinsics: [457.587, 456.134, 379.999, 255.238]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
  timeshift_cam_imu: 0.0059
"""
IMU = """#Accelerometers
accelerometer_noise_density: 2.0000e-3
accelerometer_random_walk: 3.0000e-3
#Gyroscopes
gyroscope_noise_density: 1.6968e-04
gyroscope_random_walk: 1.9393e-05
rostopic: /imu0
update_rate: 200.0
"""


def _write(tmp_path: Path, text: str, name: str = "camchain.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_camchain_values_as_written(tmp_path: Path) -> None:
    chain = read_camchain(_write(tmp_path, CAMCHAIN))
    c0, c1 = chain.cameras["cam0"], chain.cameras["cam1"]
    assert c0.intrinsics.tolist() == [458.654, 457.296, 367.215, 248.375]
    assert c0.distortion.tolist() == [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
    assert (c0.width, c0.height, c0.distortion_model, c0.rostopic) == (752, 480, "radtan", "/cam0/image_raw")
    assert c0.timeshift_cam_imu == 0.0059
    assert c0.T_cam_imu is not None and c0.T_cam_imu[0].tolist() == [0.0148655429818, 0.999557249008, -0.0257744366974,
                                                                      0.065222909683]
    assert c0.T_cn_cnm1 is None
    assert c1.distortion_model == "equidistant" and c1.distortion.tolist() == [0.1, -0.02, 0.003, -0.0004]
    assert c1.T_cn_cnm1 is not None and c1.T_cn_cnm1[0, 3] == -0.110073808127187


def test_imu_yaml_flat_and_nested(tmp_path: Path) -> None:
    flat = read_imu_yaml(_write(tmp_path, IMU, "imu.yaml"))
    assert (flat.accelerometer_noise_density, flat.accelerometer_random_walk) == (2.0e-3, 3.0e-3)
    assert (flat.gyroscope_noise_density, flat.gyroscope_random_walk) == (1.6968e-04, 1.9393e-05)
    assert (flat.update_rate, flat.rostopic) == (200.0, "/imu0")
    nested = "imu0:\n" + "".join(f"  {line}\n" for line in IMU.splitlines())
    assert read_imu_yaml(_write(tmp_path, nested, "imu2.yaml")).gyroscope_noise_density == 1.6968e-04


def test_distortion_none_needs_no_coefficients(tmp_path: Path) -> None:
    text = CAMCHAIN.replace("  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]\n", "")
    text = text.replace("distortion_model: radtan", "distortion_model: none")
    c0 = read_camchain(_write(tmp_path, text)).cameras["cam0"]
    assert c0.distortion_model == "none" and c0.distortion.tolist() == [0.0] * 4


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("  intrinsics: [458.654, 457.296, 367.215, 248.375]\n", ""), "cam0: no 'intrinsics'"),
        (("  resolution: [752, 480]\n  rostopic: /cam0", "  rostopic: /cam0"), "cam0: no 'resolution'"),
        (("distortion_model: radtan", "distortion_model: fov"), "cam0.distortion_model 'fov' is unknown"),
        (("camera_model: pinhole\n  distortion_coeffs: [-0.28", "camera_model: omni\n  distortion_coeffs: [-0.28"),
         "only pinhole"),
        # a scaled rotation: not rigid
        (("- [0.0148655429818, 0.999557249008, -0.0257744366974, 0.065222909683]",
          "- [0.0297310859636, 1.999114498016, -0.0515488733948, 0.065222909683]"), "cam0.T_cam_imu: not a rigid"),
        (("- [0.0, 0.0, 0.0, 1.0]\n  cam_overlaps: [1]", "- [0.0, 0.0, 1.0, 1.0]\n  cam_overlaps: [1]"),
         "cam0.T_cam_imu: not a rigid"),
        (("intrinsics: [458.654, 457.296, 367.215, 248.375]", "intrinsics: [458.654, 457.296, 367.215]"),
         "cam0.intrinsics must be 4 finite numbers"),
        (("intrinsics: [458.654,", "intrinsics: [-458.654,"), "focal lengths must be positive"),
        (("resolution: [752, 480]\n  rostopic: /cam0", "resolution: [752.5, 480]\n  rostopic: /cam0"), "whole numbers"),
    ],
)
def test_camchain_bad_input(tmp_path: Path, edit: tuple[str, str], match: str) -> None:
    assert edit[0] in CAMCHAIN
    p = _write(tmp_path, CAMCHAIN.replace(edit[0], edit[1], 1))
    with pytest.raises(BadInput, match=match) as err:
        read_camchain(p)
    assert str(p) in str(err.value) and "\n" not in str(err.value)


def _drop(text: str, cam: str, key: str) -> str:
    """``text`` without ``key`` (and its four matrix rows) in the section of ``cam``."""
    head, section = text.split(f"{cam}:\n", 1)
    rest = ""
    if "\ncam" in section:
        section, rest = section.split("\ncam", 1)
        rest = "\ncam" + rest
    lines = section.splitlines()
    i = lines.index(f"  {key}:")
    return head + f"{cam}:\n" + "\n".join(lines[:i] + lines[i + 5 :]) + rest


def test_camchain_missing_extrinsics(tmp_path: Path) -> None:
    with pytest.raises(BadInput, match="cam0: no 'T_cam_imu'"):
        read_camchain(_write(tmp_path, _drop(CAMCHAIN, "cam0", "T_cam_imu")))
    # cam1 with one of its two extrinsics is enough, with neither it is not
    read_camchain(_write(tmp_path, _drop(CAMCHAIN, "cam1", "T_cam_imu")))
    read_camchain(_write(tmp_path, _drop(CAMCHAIN, "cam1", "T_cn_cnm1")))
    neither = _drop(_drop(CAMCHAIN, "cam1", "T_cam_imu"), "cam1", "T_cn_cnm1")
    with pytest.raises(BadInput, match="cam1: no 'T_cn_cnm1' nor 'T_cam_imu'"):
        read_camchain(_write(tmp_path, neither))
    with pytest.raises(BadInput, match="no 'cam1' in the Kalibr camchain"):
        read_camchain(_write(tmp_path, CAMCHAIN.split("cam1:")[0]))


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("gyroscope_random_walk: 1.9393e-05\n", ""), "no 'gyroscope_random_walk'"),
        (("update_rate: 200.0", "update_rate: fast"), "update_rate = 'fast'"),
        (("accelerometer_noise_density: 2.0000e-3", "accelerometer_noise_density: -2.0e-3"), "positive finite"),
    ],
)
def test_imu_yaml_bad_input(tmp_path: Path, edit: tuple[str, str], match: str) -> None:
    assert edit[0] in IMU
    p = _write(tmp_path, IMU.replace(*edit), "imu.yaml")
    with pytest.raises(BadInput, match=match) as err:
        read_imu_yaml(p)
    assert str(p) in str(err.value)


def test_not_a_mapping(tmp_path: Path) -> None:
    with pytest.raises(BadInput, match="must be a mapping"):
        read_camchain(_write(tmp_path, "- 1\n- 2\n"))
