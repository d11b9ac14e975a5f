"""Stereo front end of the VIO: grid features tracked by pyramidal KLT and matched left -> right.

Per stereo frame (docs/methods.md §9.1):

1. one image pyramid per image (``cv2.buildOpticalFlowPyramid``), kept for the next frame and
   used by every KLT call of the frame (temporal, stereo, back-check);
2. temporal tracking of the left features, previous -> current, by pyramidal Lucas-Kanade
   starting from the gyro prediction: the infinite homography of the rotation
   ``R_C0_C1`` of the current left camera frame C1 in the previous one C0 (pixel ->
   undistorted ray x0 -> ``R_C0_C1^T x0`` -> distorted pixel);
3. two-point RANSAC of the tracked points with the gyro rotation (:mod:`mavtool.vio.ransac`);
4. grid detection topping up cells below their minimum (:mod:`mavtool.vio.features`), new ids;
5. stereo matching left -> right of every feature by KLT from the extrinsic guesses (the left
   ray at each of ``stereo_depths`` projected into the right camera), an optional right -> left
   back-check and the epipolar check with ``E = [t]x R`` of ``T_C2_C1``; a tracked feature
   starts from its last right position moved by the gyro rotation instead. Features without
   a stereo match are dropped (the right image is re-matched from the left each frame).

Frames: C1/C2 the left/right optical frames (x right, y down, z forward); ``T_C2_C1`` maps
left-camera points into the right camera, ``p_C2 = R_C2_C1 p_C1 + t_C2_C1`` (m).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from mavtool.errors import BadInput
from mavtool.geometry import skew
from mavtool.vio.features import detect_on_grid, prune_per_cell
from mavtool.vio.frontend_params import FrontEndParams
from mavtool.vio.ransac import two_point_ransac
from mavtool.vio.undistort import CameraModel

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Pyramid = list[NDArray[np.uint8]]


def camera_rotation(R_I0_I1: FloatArray, R_I_C: FloatArray) -> FloatArray:
    """Rotation of the current camera frame in the previous one, ``R_C0_C1 = R_I_C^T R_I0_I1 R_I_C``,
    from the integrated gyro rotation ``R_I0_I1`` of the IMU frame and the camera-IMU rotation
    ``R_I_C`` (camera axes in the IMU frame)."""
    R_I_C = np.asarray(R_I_C, np.float64)
    return R_I_C.T @ np.asarray(R_I0_I1, np.float64) @ R_I_C


def build_pyramid(image: NDArray[np.uint8], params: FrontEndParams) -> Pyramid:
    """The KLT image pyramid of a uint8 mono image: ``klt_levels + 1`` images, each half the
    size of the one below (``cv2.buildOpticalFlowPyramid``, without derivatives)."""
    win = (params.klt_window, params.klt_window)
    _, pyr = cv2.buildOpticalFlowPyramid(image, win, params.klt_levels, withDerivatives=False)
    return [np.asarray(level, np.uint8) for level in pyr]


def klt(pyr0: Pyramid, pyr1: Pyramid, uv0: NDArray[np.floating], guess: NDArray[np.floating] | None,
        params: FrontEndParams, shape: tuple[int, int], top_level: int | None = None) -> tuple[NDArray[np.float32], BoolArray]:
    """Pyramidal Lucas-Kanade from image 0 to image 1 on given pyramids: (n, 2) pixels in image 1
    (float32) and the (n,) mask of points tracked, under ``klt_max_error`` and inside the image.

    Coarse to fine (Bouguet): at level L the points are ``uv / 2^L``, the initial estimate the
    finer-scaled result of level L + 1 (on top: ``guess / 2^top``); each level is one
    ``cv2.calcOpticalFlowPyrLK`` call with ``maxLevel=0`` and ``OPTFLOW_USE_INITIAL_FLOW`` on
    that level's images, so the pyramids built once per image serve every tracking call.
    A point failing on a coarse level keeps its estimate; the status is that of level 0.
    ``guess``: initial positions in image 1; None (or NaN rows) starts at ``uv0``.
    ``top_level``: the coarsest level used (None: the pyramids' top; 0 when the guess is already
    within the window, as in the back-check).
    """
    p0 = np.asarray(uv0, np.float32).reshape(-1, 2)
    n = p0.shape[0]
    if n == 0:
        return np.zeros((0, 2), np.float32), np.zeros(0, bool)
    g = p0.copy() if guess is None else np.asarray(guess, np.float32).reshape(-1, 2)
    g = np.where(np.all(np.isfinite(g), axis=1)[:, None], g, p0)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, params.klt_iterations, params.klt_epsilon)
    win = (params.klt_window, params.klt_window)
    top = min(len(pyr0), len(pyr1)) - 1
    if top_level is not None:
        top = max(0, min(top, top_level))
    est = g / np.float32(2 ** top)
    status = np.zeros(n, bool)
    err = np.full(n, np.inf, np.float32)
    for level in range(top, -1, -1):
        scale = np.float32(2.0 ** -level)
        q0 = np.ascontiguousarray((p0 * scale).reshape(-1, 1, 2))
        q1 = np.ascontiguousarray(est.reshape(-1, 1, 2))
        out, st, e = cv2.calcOpticalFlowPyrLK(pyr0[level], pyr1[level], q0, q1.copy(), winSize=win, maxLevel=0,
                                              criteria=crit, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        status = st.reshape(-1) == 1
        est = np.where(status[:, None], out.reshape(-1, 2), est).astype(np.float32)
        err = np.asarray(e, np.float32).reshape(-1)
        if level:
            est = est * np.float32(2.0)
    h, w = shape
    ok = status & (err < params.klt_max_error)
    ok &= (est[:, 0] >= 0) & (est[:, 0] <= w - 1) & (est[:, 1] >= 0) & (est[:, 1] <= h - 1)
    return est.astype(np.float32), ok


def predict_rotation(cam: CameraModel, uv0: NDArray[np.floating], R_C0_C1: FloatArray) -> FloatArray:
    """(n, 2) pixels of the previous frame -> (n, 2) predicted pixels under the pure rotation
    ``R_C0_C1`` (infinite homography ``K R_C0_C1^T K^-1`` with the distortion applied)."""
    xy = cam.undistort(uv0)
    rays = np.concatenate([xy, np.ones((xy.shape[0], 1))], axis=1)
    return cam.project_rays(rays @ np.asarray(R_C0_C1, np.float64))


def stereo_guess(left: CameraModel, right: CameraModel, xy1: FloatArray, T_C2_C1: FloatArray, depth: float) -> FloatArray:
    """(n, 2) right-image pixels of the left normalised points ``xy1`` placed at ``depth`` (m)."""
    p1 = np.concatenate([xy1, np.ones((xy1.shape[0], 1))], axis=1) * depth
    p2 = p1 @ T_C2_C1[:3, :3].T + T_C2_C1[:3, 3]
    return right.project_rays(p2)


def epipolar_distance(xy1: FloatArray, xy2: FloatArray, T_C2_C1: FloatArray) -> FloatArray:
    """(n,) distances of the right points ``xy2`` from the epipolar lines ``E x1`` of the left
    points ``xy1`` (normalised units of the right camera), ``E = [t_C2_C1]x R_C2_C1``."""
    E = skew(T_C2_C1[:3, 3]) @ T_C2_C1[:3, :3]
    h1 = np.concatenate([xy1, np.ones((xy1.shape[0], 1))], axis=1)
    h2 = np.concatenate([xy2, np.ones((xy2.shape[0], 1))], axis=1)
    lines = h1 @ E.T
    den = np.hypot(lines[:, 0], lines[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.abs(np.sum(lines * h2, axis=1)) / den
    return np.where(den > 1e-15, d, np.inf)


@dataclass(frozen=True)
class StereoMatch:
    """Stereo matches of left features: right pixels (n, 2) float32, normalised left/right
    coordinates (n, 2) float64 and the (n,) mask of accepted matches."""

    uv_right: NDArray[np.float32]
    xy_left: FloatArray
    xy_right: FloatArray
    ok: BoolArray


def match_stereo(left: CameraModel, right: CameraModel, T_C2_C1: FloatArray, pyr_l: Pyramid, pyr_r: Pyramid,
                 uv_left: NDArray[np.floating], params: FrontEndParams, shape: tuple[int, int],
                 prior: NDArray[np.floating] | None = None) -> StereoMatch:
    """KLT left -> right from the extrinsic guess, optional back-check, epipolar check.

    The first guesses are ``prior`` (n, 2) right pixels where given and finite (a tracked
    feature's last right position moved by the gyro rotation) and the left rays at the first of
    ``stereo_depths`` for the others, in one KLT call; points not matched are tried again from
    the rays at the next depths in turn (a near floor and a far wall in one image).
    """
    uv_left = np.asarray(uv_left, np.float64).reshape(-1, 2)
    xy1 = left.undistort(uv_left)
    n = uv_left.shape[0]
    uv_r = np.full((n, 2), np.nan, np.float32)
    ok = np.zeros(n, bool)
    has_prior = np.zeros(n, bool) if prior is None else np.all(np.isfinite(np.asarray(prior).reshape(-1, 2)), axis=1)
    for attempt, depth in enumerate(params.stereo_depths):
        todo = np.flatnonzero(~ok)
        if todo.size == 0:
            break
        guess = stereo_guess(left, right, xy1[todo], T_C2_C1, depth)
        if attempt == 0 and prior is not None:  # one KLT call: the prior where there is one
            use = has_prior[todo]
            guess[use] = np.asarray(prior, np.float64).reshape(-1, 2)[todo[use]]
        uv_t, ok_t = klt(pyr_l, pyr_r, uv_left[todo], guess, params, shape)
        if params.back_check:
            # started at the left point itself: a good match returns at once, level 0 suffices
            uv_back, ok_b = klt(pyr_r, pyr_l, uv_t, uv_left[todo], params, shape, top_level=0)
            err = np.linalg.norm(uv_back.astype(np.float64) - uv_left[todo], axis=1)
            ok_t &= ok_b & (err < params.back_check_threshold)
        ok_t &= epipolar_distance(xy1[todo], right.undistort(uv_t), T_C2_C1) < params.epipolar_threshold / right.focal
        uv_r[todo[ok_t]] = uv_t[ok_t]
        ok[todo[ok_t]] = True
    xy2 = np.full((n, 2), np.nan)
    xy2[ok] = right.undistort(uv_r[ok])
    return StereoMatch(uv_r, xy1, xy2, ok)


@dataclass(frozen=True)
class StereoFrame:
    """The front end's output for one stereo frame.

    ``ids`` (n,) int64 feature ids (a new id for each new feature, never reused); ``uv_left`` /
    ``uv_right`` (n, 2) float32 pixels; ``xy_left`` / ``xy_right`` (n, 2) float64 undistorted
    normalised coordinates; ``timing_ms``: ``pyramid``, ``tracking``, ``detection``, ``stereo``
    (wall time of each stage, ms); ``klt_tracks``: features tracked from the previous frame by KLT
    (before RANSAC), ``still_tracks``: how many of them moved less than ``still_motion_px``.
    """

    stamp: float
    ids: NDArray[np.int64]
    uv_left: NDArray[np.float32]
    uv_right: NDArray[np.float32]
    xy_left: FloatArray
    xy_right: FloatArray
    timing_ms: dict[str, float] = field(default_factory=dict)
    klt_tracks: int = 0
    still_tracks: int = 0


class StereoFrontEnd:
    """Feature tracks over a stream of stereo frames (see the module docstring).

    ``left`` / ``right``: the camera models; ``T_C2_C1``: 4x4 pose of the left camera in the
    right one (``p_C2 = R p_C1 + t``, m).
    """

    def __init__(self, left: CameraModel, right: CameraModel, T_C2_C1: FloatArray,
                 params: FrontEndParams | None = None) -> None:
        self.left = left
        self.right = right
        self.T_C2_C1 = np.asarray(T_C2_C1, np.float64).copy()
        self.params = params or FrontEndParams()
        self._next_id = 0
        self._pyr: Pyramid | None = None
        self._ids = np.zeros(0, np.int64)
        self._uv = np.zeros((0, 2), np.float32)
        self._uv_right = np.zeros((0, 2), np.float32)
        self.shape = (left.camera.height, left.camera.width)

    def _check(self, image: NDArray[np.uint8], name: str) -> None:
        if image.dtype != np.uint8 or image.ndim != 2 or tuple(image.shape) != self.shape:
            raise BadInput(None, f"{name} image is {image.dtype} {image.shape}, expected uint8 {self.shape} "
                                 "(mono, the size of the camera model)")

    def process(self, left_img: NDArray[np.uint8], right_img: NDArray[np.uint8], stamp: float,
                R_C0_C1: FloatArray | None = None) -> StereoFrame:
        """Track, detect and stereo-match one frame. ``R_C0_C1``: rotation of the current left
        camera frame in the previous one (from the gyro, :func:`camera_rotation`); None: identity."""
        self._check(left_img, "left")
        self._check(right_img, "right")
        p = self.params
        R = np.eye(3) if R_C0_C1 is None else np.asarray(R_C0_C1, np.float64)
        t0 = time.perf_counter()
        pyr_l = build_pyramid(left_img, p)
        pyr_r = build_pyramid(right_img, p)
        t1 = time.perf_counter()
        ids, uv, uv_r = self._ids, self._uv, self._uv_right
        n_klt = n_still = 0
        if self._pyr is not None and ids.size:
            guess = predict_rotation(self.left, uv, R)
            uv_new, ok = klt(self._pyr, pyr_l, uv, guess, p, self.shape)
            n_klt = int(ok.sum())
            n_still = int(np.sum(ok & (np.linalg.norm(uv_new - uv, axis=1) < p.still_motion_px)))
            if ok.sum() >= p.min_ransac_points:
                sel = np.flatnonzero(ok)
                inl = two_point_ransac(self.left.undistort(uv[sel]), self.left.undistort(uv_new[sel]), R.T,
                                       p.ransac_threshold / self.left.focal, p.ransac_iterations, p.ransac_seed)
                ok[sel[~inl]] = False
            # the right camera turns by R_C2_C1 R R_C2_C1^T between the frames
            R_r = self.T_C2_C1[:3, :3] @ R @ self.T_C2_C1[:3, :3].T
            ids, uv, uv_r = ids[ok], uv_new[ok], predict_rotation(self.right, uv_r[ok], R_r).astype(np.float32)
            keep = prune_per_cell(uv, ids, self.shape, p)
            ids, uv, uv_r = ids[keep], uv[keep], uv_r[keep]
        t2 = time.perf_counter()
        fresh = detect_on_grid(left_img, uv, p).astype(np.float32)
        new_ids = np.arange(self._next_id, self._next_id + fresh.shape[0], dtype=np.int64)
        self._next_id += fresh.shape[0]
        ids = np.concatenate([ids, new_ids])
        uv = np.concatenate([uv.reshape(-1, 2), fresh], axis=0)
        prior = np.concatenate([np.asarray(uv_r, np.float64).reshape(-1, 2), np.full((fresh.shape[0], 2), np.nan)])
        t3 = time.perf_counter()
        m = match_stereo(self.left, self.right, self.T_C2_C1, pyr_l, pyr_r, uv, p, self.shape, prior)
        t4 = time.perf_counter()
        self._pyr, self._ids, self._uv, self._uv_right = pyr_l, ids[m.ok], uv[m.ok], m.uv_right[m.ok]
        timing = {"pyramid": 1e3 * (t1 - t0), "tracking": 1e3 * (t2 - t1), "detection": 1e3 * (t3 - t2),
                  "stereo": 1e3 * (t4 - t3)}
        return StereoFrame(stamp, self._ids.copy(), self._uv.copy(), m.uv_right[m.ok], m.xy_left[m.ok],
                           m.xy_right[m.ok], timing, n_klt, n_still)
