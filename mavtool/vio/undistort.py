"""Camera models of the VIO front end: pixels <-> normalised image coordinates (radtan, equidistant).

Frames: the camera's optical frame C (x right, y down, z forward). Normalised coordinates are
``(x, y) = (X/Z, Y/Z)`` of a point in C, undistorted; pixels (u, v) follow
:mod:`mavtool.camera` (origin at the centre of the top-left pixel).

Models:

- ``radtan`` (plumb_bob, OpenCV's standard model) with coefficients (k1, k2, p1, p2), the
  equations in :mod:`mavtool.camera`;
- ``equidistant`` (OpenCV's fisheye / Kannala-Brandt model) with (k1, k2, k3, k4):
  ``theta = atan(r)``, ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``,
  ``(x_d, y_d) = (theta_d / r) (x, y)``, ``r = sqrt(x^2 + y^2)``.

Undistortion is OpenCV's iterative inverse (``cv2.undistortPoints`` / ``cv2.fisheye.undistortPoints``)
run to convergence; projection evaluates the closed forms above.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from mavtool.camera import PinholeCamera
from mavtool.errors import ParamError

FloatArray = NDArray[np.float64]
DistortionModel = Literal["radtan", "equidistant"]

#: iteration stop of OpenCV's undistortion: 100 iterations or a step below 1e-12 (normalised units)
_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of one imager (``camera``: K and size, its own distortion ignored) and its
    distortion ``model`` with four ``coeffs`` (radtan: k1, k2, p1, p2; equidistant: k1..k4)."""

    camera: PinholeCamera
    model: DistortionModel = "radtan"
    coeffs: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.model not in ("radtan", "equidistant"):
            raise ParamError("model", self.model, "must be 'radtan' or 'equidistant'")
        if len(self.coeffs) != 4 or not all(np.isfinite(self.coeffs)):
            raise ParamError("coeffs", self.coeffs, "must be four finite distortion coefficients")

    @classmethod
    def from_pinhole(cls, cam: PinholeCamera) -> CameraModel:
        """The radtan model of a :class:`~mavtool.camera.PinholeCamera` (its own distortion)."""
        return cls(cam, "radtan", tuple(float(c) for c in cam.distortion))  # type: ignore[arg-type]

    @property
    def K(self) -> FloatArray:
        """3x3 intrinsic matrix (pixels)."""
        return self.camera.K

    @property
    def focal(self) -> float:
        """Mean focal length (pixels per normalised unit), to convert thresholds."""
        return 0.5 * (self.camera.fx + self.camera.fy)

    def undistort(self, uv: NDArray[np.floating]) -> FloatArray:
        """(n, 2) pixels -> (n, 2) undistorted normalised coordinates (float64)."""
        pts = np.ascontiguousarray(np.asarray(uv, np.float64).reshape(-1, 1, 2))
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        D = np.asarray(self.coeffs, np.float64)
        if self.model == "radtan":
            out = cv2.undistortPoints(pts, self.K, D, None, None, None, _CRITERIA)
        else:
            out = cv2.fisheye.undistortPoints(pts, self.K, D, None, None, None, _CRITERIA)
        return np.asarray(out, np.float64).reshape(-1, 2)

    def distort_normalized(self, xy: NDArray[np.floating]) -> FloatArray:
        """(n, 2) undistorted normalised -> (n, 2) distorted normalised coordinates."""
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        x, y = xy[:, 0], xy[:, 1]
        c1, c2, c3, c4 = self.coeffs
        if self.model == "radtan":
            r2 = x * x + y * y
            radial = 1.0 + r2 * (c1 + c2 * r2)
            xd = x * radial + 2.0 * c3 * x * y + c4 * (r2 + 2.0 * x * x)
            yd = y * radial + c3 * (r2 + 2.0 * y * y) + 2.0 * c4 * x * y
            return np.stack([xd, yd], axis=1)
        r = np.hypot(x, y)
        th = np.arctan(r)
        t2 = th * th
        th_d = th * (1.0 + t2 * (c1 + t2 * (c2 + t2 * (c3 + t2 * c4))))
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.where(r > 1e-12, th_d / r, 1.0)
        return xy * scale[:, None]

    def project_normalized(self, xy: NDArray[np.floating]) -> FloatArray:
        """(n, 2) undistorted normalised coordinates -> (n, 2) pixels (with distortion)."""
        d = self.distort_normalized(xy)
        c = self.camera
        return np.stack([c.fx * d[:, 0] + c.cx, c.fy * d[:, 1] + c.cy], axis=1)

    def project_rays(self, p_C: NDArray[np.floating]) -> FloatArray:
        """(n, 3) points or rays in C -> (n, 2) pixels; NaN where z <= 0."""
        p = np.asarray(p_C, np.float64).reshape(-1, 3)
        z = p[:, 2:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = np.where(z > 1e-9, p[:, :2] / z, np.nan)
        return self.project_normalized(xy)
