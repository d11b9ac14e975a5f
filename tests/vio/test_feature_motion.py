"""Feature motion between frames: the stillness measure and the check for a pattern fixed to the camera."""

from __future__ import annotations

import numpy as np

from mavtool.camera import PinholeCamera
from mavtool.geometry import se3
from mavtool.lie import so3_exp
from mavtool.vio.feature_motion import feature_motion, fixed_fraction
from mavtool.vio.frontend import StereoFrame, StereoFrontEnd
from mavtool.vio.undistort import CameraModel
from tests.vio.synthetic_images import texture, warp

CAM = PinholeCamera.d435i_infra1()
CM = CameraModel(CAM)
W, H = CAM.width, CAM.height
STEP = np.array([0.0, 0.02, 0.0])  # rad per frame about the optical y axis: ~4 px of image motion


def _frame(ids: list[int], uv: list[tuple[float, float]], klt: int = 0, still: int = 0) -> StereoFrame:
    a = np.asarray(uv, np.float32).reshape(-1, 2)
    return StereoFrame(0.0, np.asarray(ids, np.int64), a, a, a.astype(float), a.astype(float), {}, klt, still)


def test_feature_motion_of_common_ids() -> None:
    prev = _frame(list(range(12)), [(10.0 * i, 5.0) for i in range(12)])
    cur = _frame(list(range(2, 14)), [(10.0 * i + 3.0, 9.0) for i in range(2, 14)])
    d = feature_motion(prev, cur)
    assert d is not None and d.shape == (10,)
    assert np.allclose(d, 5.0)  # (3, 4) px
    assert feature_motion(None, cur) is None
    assert feature_motion(prev, _frame([0, 1], [(0.0, 5.0), (10.0, 5.0)])) is None  # too few in common


def test_fixed_fraction_needs_rotation() -> None:
    fr = _frame([0], [(1.0, 1.0)], klt=40, still=30)
    assert fixed_fraction(fr, so3_exp(STEP), CAM.fx) == 0.75
    assert fixed_fraction(fr, so3_exp(STEP * 0.1), CAM.fx) is None  # 0.4 px of rotation: cannot tell
    assert fixed_fraction(_frame([0], [(1.0, 1.0)], klt=5, still=5), so3_exp(STEP), CAM.fx) is None


def _dots() -> np.ndarray:
    """Bright blobs on a 9 x 5 grid, fixed in the image (a projector's dots moving with the camera)."""
    img = np.zeros((H, W), np.float32)
    yy, xx = np.mgrid[0:H, 0:W]
    for cx in np.linspace(30, W - 30, 9):
        for cy in np.linspace(30, H - 30, 5):
            img += 150.0 * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 1.5**2))
    return img


def _run(dots: bool) -> list[float]:
    """The front end over a camera turning in front of a faint texture, with or without fixed dots."""
    base = (texture(H, W, seed=3).astype(np.float32) * 0.3 + 70.0)
    K = CAM.K
    T = se3(np.eye(3), np.array([-0.05, 0.0, 0.0]))
    fe = StereoFrontEnd(CM, CM, T)
    out = []
    for k in range(6):
        Hm = K @ so3_exp(STEP * k).T @ np.linalg.inv(K)
        img = warp(np.clip(base, 0, 255).astype(np.uint8), Hm, W, H).astype(np.float32)
        img = np.clip(img + (_dots() if dots else 0.0), 0, 255).astype(np.uint8)
        R = so3_exp(STEP)
        fr = fe.process(img, img, 0.1 * k, None if k == 0 else R)
        if k:
            out.append(fixed_fraction(fr, R, CAM.fx))
    return out


def test_dots_fixed_to_the_camera_dominate_the_tracks() -> None:
    with_dots = _run(True)
    without = _run(False)
    assert all(f is not None and f > 0.3 for f in with_dots), with_dots
    assert all(f is not None and f < 0.05 for f in without), without
