"""How the front end's features moved between two frames: the ZUPT's stillness test and the check
for a pattern fixed to the camera (the D435 emitter's dots seen as features)."""

from __future__ import annotations

import numpy as np

from mavtool.geometry import FloatArray
from mavtool.vio.frontend import StereoFrame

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
    angle = float(np.arccos(np.clip(0.5 * (np.trace(R_C0_C1) - 1.0), -1.0, 1.0)))
    if angle * focal < MIN_ROTATION_PX or frame.klt_tracks < min_tracks:
        return None
    return frame.still_tracks / frame.klt_tracks
