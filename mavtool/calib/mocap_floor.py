"""The floor check of Fig. A-5: depth points of the floor moved to W lie on z = 0.

Depth images are registered to the camera C (realsense-ros ``depth/image_rect_raw`` is in the
left infrared imager's frame). Points p_C from depth z (m) at pixels (u, v):
p_C = z K^-1 (u, v, 1). In W: p_W = T_W_M T_M_C p_C, with T_M_C the calibrated value
("after") or the identity ("before": the marker frame taken as the camera frame, as in
Fig. A-5a). Floor points are those within ``band_m`` of z = 0 *after* calibration, and the
same pixels are used for "before".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.geometry import FloatArray


@dataclass(frozen=True)
class FloorCheck:
    """RMS / mean |z| (m) of the floor points before and after calibration, point counts."""

    rms_before_m: float
    rms_after_m: float
    mean_abs_before_m: float
    mean_abs_after_m: float
    n_points: int
    n_frames: int
    z_before: FloatArray
    z_after: FloatArray

    def to_dict(self) -> dict[str, object]:
        return {
            "rms_before_m": self.rms_before_m,
            "rms_after_m": self.rms_after_m,
            "mean_abs_before_m": self.mean_abs_before_m,
            "mean_abs_after_m": self.mean_abs_after_m,
            "n_points": self.n_points,
            "n_frames": self.n_frames,
        }


def depth_points_C(depth_m: FloatArray, K: FloatArray, stride: int = 4, max_range_m: float = 5.0) -> FloatArray:
    """(n, 3) points in C (m) of the valid depth pixels (finite, 0 < z <= max_range) on a ``stride`` grid."""
    d = depth_m[::stride, ::stride]
    v, u = np.mgrid[0 : depth_m.shape[0] : stride, 0 : depth_m.shape[1] : stride]
    ok = np.isfinite(d) & (d > 0) & (d <= max_range_m)
    z = d[ok].astype(np.float64)
    x = (u[ok] - K[0, 2]) / K[0, 0] * z
    y = (v[ok] - K[1, 2]) / K[1, 1] * z
    return np.stack([x, y, z], axis=1)


def floor_check(points_C: list[FloatArray], T_W_M: FloatArray, T_M_C: FloatArray, band_m: float = 0.15) -> FloorCheck | None:
    """Floor check over frames: point sets (n_i, 3) in C with the marker poses T_W_M (k, 4, 4).

    None when no point lies within ``band_m`` of the floor after calibration.
    """
    zb, za = [], []
    for P, T in zip(points_C, T_W_M, strict=True):
        after = P @ (T @ T_M_C)[:3, :3].T + (T @ T_M_C)[:3, 3]
        floor = np.abs(after[:, 2]) <= band_m
        before = P[floor] @ T[:3, :3].T + T[:3, 3]
        za.append(after[floor, 2])
        zb.append(before[:, 2])
    z_after = np.concatenate(za) if za else np.zeros(0)
    z_before = np.concatenate(zb) if zb else np.zeros(0)
    if z_after.size == 0:
        return None
    return FloorCheck(
        float(np.sqrt(np.mean(z_before**2))),
        float(np.sqrt(np.mean(z_after**2))),
        float(np.mean(np.abs(z_before))),
        float(np.mean(np.abs(z_after))),
        int(z_after.size),
        len(points_C),
        z_before,
        z_after,
    )
