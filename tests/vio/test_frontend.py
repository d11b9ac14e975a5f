"""Front end on synthetic images with exact geometry (plane-induced homographies)."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from mavtool.camera import PinholeCamera
from mavtool.errors import BadInput
from mavtool.geometry import se3, se3_inverse
from mavtool.lie import so3_exp
from mavtool.vio.features import detect_on_grid
from mavtool.vio.frontend import (
    StereoFrontEnd,
    build_pyramid,
    camera_rotation,
    epipolar_distance,
    klt,
    match_stereo,
    predict_rotation,
)
from mavtool.vio.frontend_params import FrontEndParams
from mavtool.vio.undistort import CameraModel
from tests.vio.synthetic_images import K_of, apply, plane_homography, texture, warp

CAM = PinholeCamera.d435i_infra1()
K = CAM.K
CM = CameraModel(CAM)
P = FrontEndParams(min_per_cell=6, max_per_cell=10)  # dense features for the image-level checks
SHAPE = (CAM.height, CAM.width)
W, H = CAM.width, CAM.height


def _inside(uv: np.ndarray, margin: float = 20.0) -> np.ndarray:
    return (uv[:, 0] > margin) & (uv[:, 0] < W - margin) & (uv[:, 1] > margin) & (uv[:, 1] < H - margin)


# --- temporal tracking with the gyro prediction -------------------------------------------------
def _rotated_pair(rotvec: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Previous image, current image after the camera rotated by R_C0_C1, R_C0_C1, H (prev -> cur)."""
    img0 = texture(H, W, seed=1)
    R = so3_exp(np.array(rotvec))
    Hm = K @ R.T @ np.linalg.inv(K)  # p_C1 = R_C0_C1^T p_C0
    return img0, warp(img0, Hm, W, H), R, Hm


def test_gyro_prediction_tracks_a_large_rotation() -> None:
    img0, img1, R, Hm = _rotated_pair([0.02, 0.12, 0.03])  # 7.2 deg, up to 47 px of flow
    uv0 = detect_on_grid(img0, np.zeros((0, 2)), P)
    truth = apply(Hm, uv0)
    keep = _inside(truth)
    uv0, truth = uv0[keep], truth[keep]
    assert np.abs(truth - uv0).max() > 40.0
    pyr0, pyr1 = build_pyramid(img0, P), build_pyramid(img1, P)
    uv1, ok = klt(pyr0, pyr1, uv0, predict_rotation(CM, uv0, R), P, SHAPE)
    err = np.linalg.norm(uv1 - truth, axis=1)
    assert ok.mean() > 0.9
    assert np.median(err[ok]) < 0.2
    assert (err[ok] < 0.3).mean() > 0.8
    # the same tracker without the prediction loses most of them
    uv1n, okn = klt(pyr0, pyr1, uv0, None, P, SHAPE)
    errn = np.linalg.norm(uv1n - truth, axis=1)
    assert (okn & (errn < 0.3)).mean() < 0.2


def test_prediction_is_the_infinite_homography() -> None:
    R = so3_exp(np.array([0.1, -0.2, 0.05]))
    uv = np.array([[10.0, 20.0], [212.0, 120.0], [400.0, 230.0]])
    ref = apply(K @ R.T @ np.linalg.inv(K), uv)
    assert np.abs(predict_rotation(CM, uv, R) - ref).max() < 1e-9


@pytest.mark.parametrize("model", ["radtan", "equidistant"])
def test_prediction_with_distortion_matches_opencv(model: str) -> None:
    coeffs = (-0.2, 0.05, 0.001, -0.002) if model == "radtan" else (-0.01, 0.04, -0.05, 0.02)
    cm = CameraModel(CAM, model, coeffs)  # type: ignore[arg-type]
    R = so3_exp(np.array([0.05, -0.08, 0.02]))
    uv = np.stack(np.meshgrid(np.linspace(30, W - 30, 9), np.linspace(30, H - 30, 6)), axis=-1).reshape(-1, 1, 2)
    D = np.asarray(coeffs)
    # reference: OpenCV's own undistortion, rotation of the rays, OpenCV's projection
    if model == "radtan":
        xy = cv2.undistortPoints(uv, K, D, None, None, None, (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14))
    else:
        xy = cv2.fisheye.undistortPoints(uv, K, D, None, None, None, (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14))
    rays = np.concatenate([xy.reshape(-1, 2), np.ones((len(uv), 1))], axis=1) @ R  # R^T x per row
    rvec = np.zeros(3)
    if model == "radtan":
        ref, _ = cv2.projectPoints(rays.reshape(-1, 1, 3), rvec, rvec, K, D)
    else:
        ref, _ = cv2.fisheye.projectPoints(rays.reshape(-1, 1, 3), rvec, rvec, K, D)
    assert np.abs(predict_rotation(cm, uv.reshape(-1, 2), R) - ref.reshape(-1, 2)).max() < 1e-5


def test_camera_rotation_conjugates_the_imu_rotation() -> None:
    R_I_C = so3_exp(np.array([1.2, -0.3, 0.4]))
    phi_I = np.array([0.01, 0.02, -0.03])
    # a rotation about axis a in I is a rotation about R_I_C^T a in C
    assert np.allclose(camera_rotation(so3_exp(phi_I), R_I_C), so3_exp(R_I_C.T @ phi_I), atol=1e-12)


# --- stereo matching ----------------------------------------------------------------------------
def _stereo_pair(R_C2_C1: np.ndarray, depth: float, seed: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Left and right images of a fronto-parallel textured plane at ``depth``, T_C2_C1, H (left -> right)."""
    t = -R_C2_C1 @ np.array([0.05, 0.0, 0.0])  # right camera 5 cm to the right of the left one
    T_C2_C1 = se3(R_C2_C1, t)
    left = texture(H, W, seed=seed)
    Hm = plane_homography(K, K, R_C2_C1, t, np.array([0.0, 0.0, 1.0]), depth)
    return left, warp(left, Hm, W, H), T_C2_C1, Hm


@pytest.mark.parametrize("rotvec", [[0.0, 0.0, 0.0], [0.01, -0.03, 0.005]], ids=["rectified", "rotated"])
def test_stereo_matches_the_plane_disparity(rotvec: list[float]) -> None:
    left, right, T, Hm = _stereo_pair(so3_exp(np.array(rotvec)), depth=1.2)
    uv = detect_on_grid(left, np.zeros((0, 2)), P)
    truth = apply(Hm, uv)
    keep = _inside(truth)
    uv, truth = uv[keep], truth[keep]
    m = match_stereo(CM, CM, T, build_pyramid(left, P), build_pyramid(right, P), uv, P, SHAPE)
    err = np.linalg.norm(m.uv_right - truth, axis=1)
    assert m.ok.mean() > 0.9
    assert np.median(err[m.ok]) < 0.15
    assert (err[m.ok] < 0.3).mean() > 0.9
    if not any(rotvec):
        assert np.allclose(uv[:, 0] - truth[:, 0], CAM.fx * 0.05 / 1.2)  # the ground truth itself


def test_epipolar_check_rejects_a_patch_moved_off_the_epipolar_line() -> None:
    left, right, T, Hm = _stereo_pair(np.eye(3), depth=1.5, seed=4)
    right = right.copy()
    right[105:175, 120:300] = right[100:170, 120:300]  # this patch moves 5 px down
    uv = detect_on_grid(left, np.zeros((0, 2)), P)
    truth = apply(Hm, uv)
    keep = _inside(truth)
    uv, truth = uv[keep], truth[keep]
    m = match_stereo(CM, CM, T, build_pyramid(left, P), build_pyramid(right, P), uv, P, SHAPE)
    moved = (truth[:, 0] > 130) & (truth[:, 0] < 290) & (truth[:, 1] > 115) & (truth[:, 1] < 165)
    clean = (truth[:, 1] < 85) | (truth[:, 1] > 195) | (truth[:, 0] < 100) | (truth[:, 0] > 320)
    assert moved.sum() >= 15 and clean.sum() >= 50
    assert (~m.ok[moved]).mean() >= 0.95
    assert m.ok[clean].mean() > 0.9


def test_epipolar_distance_closed_form() -> None:
    # rectified pair: the epipolar line of x1 is the row y = y1, the distance is |y2 - y1|
    T = se3(np.eye(3), np.array([-0.05, 0.0, 0.0]))
    x1 = np.array([[0.1, 0.2], [-0.3, 0.05]])
    x2 = np.array([[0.05, 0.21], [-0.2, 0.02]])
    assert np.allclose(epipolar_distance(x1, x2, T), [0.01, 0.03])


# --- the whole front end on a sequence ----------------------------------------------------------
def _sequence(n: int) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Left/right images of a textured plane 2 m ahead of a reference camera, a slowly rotating
    and translating stereo camera; per frame the homographies ref -> left and ref -> right."""
    Kr = K_of(CAM.fx, CAM.fy, CAM.cx + 250.0, CAM.cy + 200.0)
    ref = texture(H + 400, W + 500, seed=9)
    T_C2_C1 = se3_inverse(se3(np.eye(3), np.array([0.05, 0.0, 0.0])))
    n_plane = np.array([0.0, 0.0, 1.0])
    lefts, rights, hl, hr = [], [], [], []
    for k in range(n):
        R = so3_exp(np.array([0.004, 0.012, 0.003]) * k)
        t = np.array([0.01, -0.005, 0.0]) * k
        Hl = plane_homography(K, Kr, R, t, n_plane, 2.0)
        Hr = plane_homography(K, Kr, T_C2_C1[:3, :3] @ R, T_C2_C1[:3, :3] @ t + T_C2_C1[:3, 3], n_plane, 2.0)
        lefts.append(warp(ref, Hl, W, H))
        rights.append(warp(ref, Hr, W, H))
        hl.append(Hl)
        hr.append(Hr)
    return lefts, rights, hl, hr, T_C2_C1


def test_front_end_tracks_ids_and_matches_stereo_on_a_sequence() -> None:
    lefts, rights, hl, hr, T = _sequence(6)
    # min = max per cell: every cell that lost a feature is topped up, new ids every frame
    fe = StereoFrontEnd(CM, CM, T, dataclasses.replace(P, min_per_cell=10))
    frames = []
    for k in range(6):
        R_C0_C1 = None if k == 0 else so3_exp(np.array([0.004, 0.012, 0.003]) * (k - 1)) @ so3_exp(
            np.array([0.004, 0.012, 0.003]) * k).T
        frames.append(fe.process(lefts[k], rights[k], 0.1 * k, R_C0_C1))
    for k, f in enumerate(frames):
        assert f.ids.dtype == np.int64 and f.uv_left.dtype == np.float32
        assert len(np.unique(f.ids)) == len(f.ids) >= 100
        err_r = np.linalg.norm(f.uv_right - apply(hr[k] @ np.linalg.inv(hl[k]), f.uv_left), axis=1)
        assert np.median(err_r) < 0.2
        assert np.allclose(f.xy_left, CM.undistort(f.uv_left))
        assert set(f.timing_ms) == {"pyramid", "tracking", "detection", "stereo"}
    for k in range(1, 6):
        prev, cur = frames[k - 1], frames[k]
        common, ip, ic = np.intersect1d(prev.ids, cur.ids, return_indices=True)
        assert len(common) > 0.7 * len(prev.ids)
        truth = apply(hl[k] @ np.linalg.inv(hl[k - 1]), prev.uv_left[ip])
        err = np.linalg.norm(cur.uv_left[ic] - truth, axis=1)
        assert np.median(err) < 0.2 and np.percentile(err, 95) < 1.0
        # new features get ids above every earlier one
        fresh = np.setdiff1d(cur.ids, prev.ids)
        assert fresh.size > 0 and fresh.min() > max(f.ids.max() for f in frames[:k])


def test_images_not_matching_the_camera_are_bad_input() -> None:
    fe = StereoFrontEnd(CM, CM, se3(np.eye(3), np.array([-0.05, 0.0, 0.0])), P)
    img = np.zeros(SHAPE, np.uint8)
    with pytest.raises(BadInput, match="right image"):
        fe.process(img, np.zeros((H, W, 3), np.uint8), 0.0)
    with pytest.raises(BadInput, match="left image"):
        fe.process(img.astype(np.float32), img, 0.0)  # type: ignore[arg-type]


def test_back_check_rejects_matches_into_an_occluded_patch() -> None:
    left, right, T, Hm = _stereo_pair(np.eye(3), depth=1.5, seed=4)
    right = right.copy()
    right[90:190, 110:310] = texture(H, W, seed=11)[90:190, 110:310]  # another surface hides this part
    uv = detect_on_grid(left, np.zeros((0, 2)), P)
    truth = apply(Hm, uv)
    keep = _inside(truth)
    uv, truth = uv[keep], truth[keep]
    hidden = (truth[:, 0] > 120) & (truth[:, 0] < 300) & (truth[:, 1] > 100) & (truth[:, 1] < 180)
    pyr_l, pyr_r = build_pyramid(left, P), build_pyramid(right, P)
    m = match_stereo(CM, CM, T, pyr_l, pyr_r, uv, P, SHAPE)
    assert hidden.sum() >= 20
    assert m.ok[hidden].mean() <= 0.05
    # without the back-check some of them pass the epipolar check by chance
    m_nb = match_stereo(CM, CM, T, pyr_l, pyr_r, uv, dataclasses.replace(P, back_check=False), SHAPE)
    assert m_nb.ok[hidden].mean() > 0.05
