"""Field-of-view constraint (paper Eq. 15-16): the camera frustum as five half-spaces.

Camera C is optical (z forward, x right, y down); it looks along the MAV body x axis:
``R_B_C = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]`` (columns: x_C = -y_B, y_C = -z_B, z_C = x_B).
The frustum of a pinhole camera with image ``width x height`` and intrinsics
``fx, fy, cx, cy`` (pixels) is ``{p_C : -cx/fx <= x/z <= (width - cx)/fx,
-cy/fy <= y/z <= (height - cy)/fy, z <= range}``. Its four side planes pass through the
camera centre; ``margin`` moves that apex back along the optical axis so that the MAV's
current position lies strictly inside (the planned path starts there).

Half-spaces are returned in W as ``A_W p_W <= b_W`` (unit normals, metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavtool.camera import D435I_LEFT, R_B_C
from mavtool.geometry import FloatArray


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics (pixels); defaults: D435i left infrared, Table A-2, 424 x 240."""

    fx: float = D435I_LEFT[0]
    fy: float = D435I_LEFT[1]
    cx: float = D435I_LEFT[2]
    cy: float = D435I_LEFT[3]
    width: int = 424
    height: int = 240

    def fov_deg(self) -> tuple[float, float]:
        """Full horizontal and vertical field of view (deg)."""
        h = np.degrees(np.arctan(self.cx / self.fx) + np.arctan((self.width - self.cx) / self.fx))
        v = np.degrees(np.arctan(self.cy / self.fy) + np.arctan((self.height - self.cy) / self.fy))
        return float(h), float(v)


def frustum_halfspaces_C(cam: Intrinsics, depth_range: float, margin: float = 0.0) -> tuple[FloatArray, FloatArray]:
    """Five half-spaces ``A_C p_C <= b_C`` in the camera frame: left, right, top, bottom, far."""
    n = np.array(
        [
            [-cam.fx, 0.0, -cam.cx],  # x/z >= -cx/fx
            [cam.fx, 0.0, -(cam.width - cam.cx)],  # x/z <= (w - cx)/fx
            [0.0, -cam.fy, -cam.cy],  # y/z >= -cy/fy
            [0.0, cam.fy, -(cam.height - cam.cy)],  # y/z <= (h - cy)/fy
        ]
    )
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    apex = np.array([0.0, 0.0, -margin])
    A = np.vstack([n, [0.0, 0.0, 1.0]])
    b = np.concatenate([n @ apex, [depth_range]])
    return A, b


def frustum_halfspaces_W(
    cam: Intrinsics, T_W_C: FloatArray, depth_range: float, margin: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    """The half-spaces in W for the camera pose ``T_W_C`` (4x4): ``A_W p_W <= b_W``.

    ``p_C = R_W_C^T (p_W - t_W_C)`` so ``A_C p_C <= b_C`` becomes
    ``(A_C R_W_C^T) p_W <= b_C + A_C R_W_C^T t_W_C``.
    """
    A_C, b_C = frustum_halfspaces_C(cam, depth_range, margin)
    R = np.asarray(T_W_C)[:3, :3]
    t = np.asarray(T_W_C)[:3, 3]
    A_W = A_C @ R.T
    return A_W, b_C + A_W @ t


def frustum_corners_C(cam: Intrinsics, depth: float) -> FloatArray:
    """The four image-corner rays at depth ``depth`` (4, 3) in C."""
    u = np.array([0.0, cam.width, cam.width, 0.0])
    v = np.array([0.0, 0.0, cam.height, cam.height])
    return np.stack([(u - cam.cx) / cam.fx * depth, (v - cam.cy) / cam.fy * depth, np.full(4, depth)], axis=1)


def camera_pose_W(p_W_B: FloatArray, R_W_B: FloatArray, p_B_C: FloatArray | None = None) -> FloatArray:
    """``T_W_C`` (4x4) of the forward camera on a MAV at ``p_W_B`` with attitude ``R_W_B``."""
    T = np.eye(4)
    T[:3, :3] = R_W_B @ R_B_C
    off = np.zeros(3) if p_B_C is None else np.asarray(p_B_C, dtype=np.float64)
    T[:3, 3] = p_W_B + R_W_B @ off
    return T
