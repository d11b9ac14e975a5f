"""The landmark frame L of the camera-mocap calibration (App. A-3), from three mocap markers.

Origin at the centre marker; x along centre -> right, y along centre -> top made orthogonal
to x (Gram-Schmidt), z = x cross y (out of the landmark, towards a viewer in front of it).
Positions in metres in the mocap world W; the output is ``T_W_L`` (n, 4, 4).
"""

from __future__ import annotations

import numpy as np

from mavtool.geometry import FloatArray, se3

MIN_ANGLE_DEG = 20.0
"""The two marker directions must be at least this far from collinear (deg)."""


class DegenerateLandmark(ValueError):
    """The three markers are (nearly) collinear or coincident."""


def landmark_frame(p_center: FloatArray, p_right: FloatArray, p_top: FloatArray, min_angle_deg: float = MIN_ANGLE_DEG) -> FloatArray:
    """T_W_L (n, 4, 4) from marker positions (n, 3) each (m, frame W).

    Raises:
        DegenerateLandmark: where the centre->right and centre->top directions are closer than
            ``min_angle_deg`` to parallel (or a marker coincides with the centre one).
    """
    c = np.atleast_2d(np.asarray(p_center, dtype=np.float64))
    a = np.atleast_2d(np.asarray(p_right, dtype=np.float64)) - c
    b = np.atleast_2d(np.asarray(p_top, dtype=np.float64)) - c
    na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    if np.any(na < 1e-6) or np.any(nb < 1e-6):
        raise DegenerateLandmark("a landmark marker coincides with the centre marker")
    sin = np.linalg.norm(np.cross(a, b), axis=1) / (na * nb)
    worst = float(np.rad2deg(np.arcsin(np.clip(sin.min(), 0.0, 1.0))))
    if worst < min_angle_deg:
        raise DegenerateLandmark(
            f"landmark markers are nearly collinear (angle {worst:.2f} deg between centre->right and centre->top, "
            f"need >= {min_angle_deg:g} deg)"
        )
    x = a / na[:, None]
    y = b - np.einsum("ni,ni->n", b, x)[:, None] * x
    y /= np.linalg.norm(y, axis=1)[:, None]
    z = np.cross(x, y)
    return se3(np.stack([x, y, z], axis=-1), c)
