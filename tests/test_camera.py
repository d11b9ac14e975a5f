"""The shared camera model (mavtool.camera): projection, R_B_C and the CameraInfo parser."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mavtool.camera import D435I_DEPTH, R_B_C, R_C_B, PinholeCamera, parse_camera_info
from mavtool.errors import BadInput


def _info(model: str, d: list[float]) -> SimpleNamespace:
    return SimpleNamespace(width=424, height=240, distortion_model=model, d=np.asarray(d),
                           k=np.array([200.0, 0.0, 210.0, 0.0, 201.0, 120.0, 0.0, 0.0, 1.0]))


def test_projection_of_a_known_point() -> None:
    cam = PinholeCamera(424, 240, 200.0, 201.0, 210.0, 120.0)
    # (0.5, -0.2, 2.0): x/z = 0.25, y/z = -0.1 -> u = 200*0.25 + 210, v = 201*(-0.1) + 120
    assert np.allclose(cam.project(np.array([0.5, -0.2, 2.0])), [260.0, 99.9])
    assert np.allclose(cam.backproject(260.0, 99.9, 2.0), [0.5, -0.2, 2.0])
    assert np.all(np.isnan(cam.project(np.array([0.0, 0.0, -1.0]))))


def test_d435i_depth_is_the_rectified_left_imager() -> None:
    assert D435I_DEPTH == PinholeCamera.d435i_infra1()
    assert (D435I_DEPTH.width, D435I_DEPTH.height, D435I_DEPTH.fx) == (424, 240, 212.13645)
    assert not D435I_DEPTH.is_distorted


def test_R_B_C_maps_body_forward_to_optical_forward() -> None:
    assert np.allclose(R_C_B @ [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])  # body x (forward) -> camera z
    assert np.allclose(R_B_C @ [0.0, 0.0, 1.0], [1.0, 0.0, 0.0])
    assert np.allclose(R_B_C @ R_C_B, np.eye(3))
    assert np.isclose(np.linalg.det(R_B_C), 1.0)


def test_parser_strict_rejects_an_unknown_distortion_model() -> None:
    with pytest.raises(BadInput, match="distortion model 'fisheye9' is not supported") as exc:
        parse_camera_info(_info("fisheye9", [0.1, 0.2, 0.0, 0.0]), path="x.mcap", topic="/cam/camera_info")
    assert exc.value.topic == "/cam/camera_info"


def test_parser_lenient_takes_an_unknown_distortion_model_as_undistorted() -> None:
    info = parse_camera_info(_info("fisheye9", [0.1, 0.2, 0.0, 0.0]), lenient=True)
    assert info.D.size == 0
    assert info.pinhole() == PinholeCamera(424, 240, 200.0, 201.0, 210.0, 120.0)


def test_parser_keeps_plumb_bob_in_both_modes() -> None:
    d = [0.01, -0.02, 0.001, 0.002, 0.0]
    strict = parse_camera_info(_info("plumb_bob", d))
    assert np.array_equal(strict.D, d)
    assert np.array_equal(strict.K, [[200.0, 0.0, 210.0], [0.0, 201.0, 120.0], [0.0, 0.0, 1.0]])
    assert parse_camera_info(_info("plumb_bob", d), lenient=True).pinhole().distortion == (0.01, -0.02, 0.001, 0.002)


def test_parser_strict_checks_K_and_D() -> None:
    bad_k = _info("plumb_bob", [])
    bad_k.k = np.zeros(9)
    with pytest.raises(BadInput, match="no valid intrinsics"):
        parse_camera_info(bad_k)
    with pytest.raises(BadInput, match="D has 3 values"):
        parse_camera_info(_info("plumb_bob", [0.1, 0.2, 0.3]))
    assert parse_camera_info(_info("plumb_bob", [0.1, 0.2, 0.3]), lenient=True).D.size == 0


def test_camera_info_fields_round_trip() -> None:
    cam = PinholeCamera.d435i_infra1(rectified=False)
    info = parse_camera_info(SimpleNamespace(**cam.camera_info_fields()))
    assert info.pinhole() == cam
