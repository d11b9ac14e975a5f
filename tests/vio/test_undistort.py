"""Camera models of the front end: undistortion round trips and projection against OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mavtool.camera import PinholeCamera
from mavtool.errors import ParamError
from mavtool.vio.undistort import CameraModel

CAM = PinholeCamera.d435i_infra1()
CASES = [("radtan", (-0.28, 0.07, 0.001, -0.0015)), ("equidistant", (-0.01, 0.05, -0.08, 0.03))]


def _pixels() -> np.ndarray:
    uu, vv = np.meshgrid(np.linspace(0, CAM.width - 1, 25), np.linspace(0, CAM.height - 1, 15))
    return np.stack([uu.ravel(), vv.ravel()], axis=1)


@pytest.mark.parametrize(("model", "coeffs"), CASES)
def test_round_trip_pixels(model: str, coeffs: tuple[float, float, float, float]) -> None:
    cm = CameraModel(CAM, model, coeffs)  # type: ignore[arg-type]
    uv = _pixels()
    assert np.abs(cm.project_normalized(cm.undistort(uv)) - uv).max() < 1e-6


@pytest.mark.parametrize(("model", "coeffs"), CASES)
def test_projection_matches_opencv(model: str, coeffs: tuple[float, float, float, float]) -> None:
    rng = np.random.default_rng(1)
    xy = rng.uniform(-0.9, 0.9, (200, 2))
    obj = np.concatenate([xy, np.ones((200, 1))], axis=1).reshape(-1, 1, 3)
    D = np.asarray(coeffs, np.float64)
    if model == "radtan":
        ref, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), CAM.K, D)
    else:
        ref, _ = cv2.fisheye.projectPoints(obj, np.zeros(3), np.zeros(3), CAM.K, D)
    cm = CameraModel(CAM, model, coeffs)  # type: ignore[arg-type]
    assert np.abs(cm.project_normalized(xy) - ref.reshape(-1, 2)).max() < 1e-6
    # and back: the normalised coordinates of those pixels
    assert np.abs(cm.undistort(ref.reshape(-1, 2)) - xy).max() < 1e-6


def test_radtan_undistortion_matches_pinhole_camera() -> None:
    cam = PinholeCamera.d435i_infra1(rectified=False)
    cm = CameraModel.from_pinhole(cam)
    uv = _pixels()
    x, y = cam.undistort((uv[:, 0] - cam.cx) / cam.fx, (uv[:, 1] - cam.cy) / cam.fy)
    assert np.abs(cm.undistort(uv) - np.stack([x, y], axis=1)).max() < 1e-9


def test_undistorted_camera_is_k_inverse() -> None:
    cm = CameraModel(CAM)
    uv = _pixels()
    ref = np.stack([(uv[:, 0] - CAM.cx) / CAM.fx, (uv[:, 1] - CAM.cy) / CAM.fy], axis=1)
    assert np.abs(cm.undistort(uv) - ref).max() < 1e-12


def test_bad_model_is_a_param_error() -> None:
    with pytest.raises(ParamError):
        CameraModel(CAM, "kb8", (0.0, 0.0, 0.0, 0.0))  # type: ignore[arg-type]
