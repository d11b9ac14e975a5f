"""Absolute trajectory error (thesis Eq. 4-6) of associated, aligned poses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.geometry import FloatArray, rotation_angle
from mavtool.trajectory import Trajectory


@dataclass(frozen=True)
class AteSeries:
    """Per-pose errors: ``trans`` ||p_ref - p_est|| in metres, ``rot_deg`` angle of R_ref^T R_est in degrees."""

    t: FloatArray
    trans: FloatArray
    rot_deg: FloatArray


def ate(ref: Trajectory, est_aligned: Trajectory) -> AteSeries:
    """ATE of the associated pairs (same length, pose i with pose i)."""
    trans = np.linalg.norm(ref.p_W - est_aligned.p_W, axis=1)
    R_err = np.einsum("nji,njk->nik", ref.R_W_X, est_aligned.R_W_X)
    return AteSeries(ref.t, trans, np.degrees(rotation_angle(R_err)))
