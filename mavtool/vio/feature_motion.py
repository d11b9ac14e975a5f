"""How the image content moved between two frames: the ZUPT's stillness test, the check for a
pattern fixed to the camera (the D435 emitter's dots seen as features), and the images' view of a
still window the IMU found (constant-velocity flight looks still to an IMU)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mavtool.geometry import FloatArray, rotation_angle
from mavtool.vio.features import detect_on_grid
from mavtool.vio.frontend import StereoFrame, build_pyramid, klt
from mavtool.vio.frontend_params import FrontEndParams

#: the camera has turned enough to tell a fixed pattern when the rotation moves the scene this much (pixels)
MIN_ROTATION_PX = 3.0


def feature_motion(prev: StereoFrame | None, cur: StereoFrame, min_common: int = 10) -> FloatArray | None:
    """Left-image motion (pixels) of the features tracked from ``prev`` to ``cur``; None when
    fewer than ``min_common`` features are in both."""
    if prev is None:
        return None
    common, i_cur, i_prev = np.intersect1d(cur.ids, prev.ids, return_indices=True)
    if common.size < min_common:
        return None
    d: FloatArray = np.linalg.norm(np.asarray(cur.uv_left, np.float64)[i_cur] - np.asarray(prev.uv_left, np.float64)[i_prev], axis=1)
    return d


def fixed_fraction(frame: StereoFrame, R_C0_C1: FloatArray, focal: float, min_tracks: int = 10) -> float | None:
    """Fraction of the KLT tracks into ``frame`` that stayed still (``frame.still_tracks``) although
    the camera turned by at least MIN_ROTATION_PX worth of image motion (``R_C0_C1``, ``focal`` in
    pixels): features fixed to the camera. None when the rotation is too small to tell or fewer
    than ``min_tracks`` features were tracked."""
    angle = float(rotation_angle(R_C0_C1))
    if angle * focal < MIN_ROTATION_PX or frame.klt_tracks < min_tracks:
        return None
    return frame.still_tracks / frame.klt_tracks


def image_motion(left_a: NDArray[np.uint8], left_b: NDArray[np.uint8], params: FrontEndParams) -> float | None:
    """Median motion (pixels) of grid corners of ``left_a`` tracked by KLT into ``left_b`` (no
    prediction); None when fewer than 10 corners were tracked. A still camera gives ~0.1 px; a
    camera moving at 1 m/s in a room, tens of pixels per second."""
    shape = (int(left_a.shape[0]), int(left_a.shape[1]))
    uv = detect_on_grid(left_a, np.zeros((0, 2)), params).astype(np.float32)
    if uv.shape[0] < 10:
        return None
    uv_b, ok = klt(build_pyramid(left_a, params), build_pyramid(left_b, params), uv, None, params, shape)
    if ok.sum() < 10:
        return None
    return float(np.median(np.linalg.norm(uv_b[ok].astype(np.float64) - uv[ok], axis=1)))
