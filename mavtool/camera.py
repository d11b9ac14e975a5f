"""Pinhole camera with radial-tangential distortion, D435i infrared imagers (Table A-2).

Frames: the camera's optical frame C has x right, y down, z forward (metres). Pixel
coordinates (u, v) have their origin at the *centre* of the top-left pixel (ROS / OpenCV
convention), so pixel (col, row) looks along ``((col - cx)/fx, (row - cy)/fy, 1)`` for an
undistorted camera.

Distortion model ``plumb_bob`` / radtan (k1, k2, p1, p2) on normalised coordinates
``(x, y) = (X/Z, Y/Z)``: ``x_d = x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2)``,
``y_d = y (1 + k1 r^2 + k2 r^4) + p1 (r^2 + 2 y^2) + 2 p2 x y``, ``u = fx x_d + cx``.

Streams: realsense-ros publishes ``image_rect_raw``: infrared images rectified on the
device, i.e. both imagers share one set of intrinsics with zero distortion and differ by a
pure translation of the baseline along x_C. ``d435i_infra1()`` / ``d435i_infra2()``
(``rectified=True``, the default) return that rectified pair, built on the left imager's
Table A-2 intrinsics. ``rectified=False`` gives each imager's own Table A-2 intrinsics and
radtan coefficients, for a raw (distorted) stream; the renderer supports both.

Depth (``/camera/depth/image_rect_raw``) is registered to the left imager: same
intrinsics, same frame C.

Also here, so that every package takes them from one place: the fixed rotation ``R_B_C``
between the optical frame C and the camera-centred FLU body frame B (x forward, y left,
z up; x_B = z_C, y_B = -x_C, z_B = -y_C), the default depth camera :data:`D435I_DEPTH`,
and the one sensor_msgs/CameraInfo parser :func:`parse_camera_info` (strict by default;
``lenient=True`` where synthetic or detection logs are read, see its docstring).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from os import PathLike
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mavtool.errors import BadInput

FloatArray = NDArray[np.float64]

D435I_BASELINE_M = 0.050
"""Stereo baseline (m): the right imager C2 sits at +0.050 m along x_C of the left one."""

T_C1_C2: FloatArray = np.array(
    [[1.0, 0.0, 0.0, D435I_BASELINE_M], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)
"""Pose of the right infrared camera C2 in the left one C1 (4x4); treat as read-only."""
T_C1_C2.setflags(write=False)

#: Table A-2 (thesis App. A-2), left / right infrared imager: fx, fy, cx, cy, (k1, k2, r1=p1, r2=p2)
D435I_LEFT = (212.13645, 211.83443, 212.85793, 119.22672, (0.00182, -0.00354, 0.00023, 0.00034))
D435I_RIGHT = (212.30128, 211.99693, 213.30177, 119.82929, (0.00169, -0.00604, 0.00013, 0.00075))

#: Table A-1 (thesis App. A-1), the D435i's Bosch BMI055 IMU by Allan variance: white-noise and
#: bias random-walk densities of the accelerometer (m/s^2/sqrt(Hz), m/s^3/sqrt(Hz)) and the gyro
#: (rad/s/sqrt(Hz), rad/s^2/sqrt(Hz))
D435I_IMU_NOISE = {"accel_white": 1.317e-3, "accel_walk": 3.163e-4, "gyro_white": 1.143e-4, "gyro_walk": 3.013e-6}

#: rotation of the optical frame C (x right, y down, z forward) in the FLU body frame B
#: (columns: C's axes in B); treat as read-only
R_B_C: FloatArray = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
R_C_B: FloatArray = R_B_C.T.copy()


@dataclass(frozen=True)
class PinholeCamera:
    """Pinhole intrinsics (pixels) and radtan distortion (k1, k2, p1, p2) of a width x height imager."""

    width: int = 424
    height: int = 240
    fx: float = D435I_LEFT[0]
    fy: float = D435I_LEFT[1]
    cx: float = D435I_LEFT[2]
    cy: float = D435I_LEFT[3]
    distortion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    @classmethod
    def d435i_infra1(cls, rectified: bool = True) -> PinholeCamera:
        """Left infrared imager (also the depth frame). Rectified: Table A-2 left K, zero distortion."""
        fx, fy, cx, cy, dist = D435I_LEFT
        return cls(424, 240, fx, fy, cx, cy, (0.0, 0.0, 0.0, 0.0) if rectified else dist)

    @classmethod
    def d435i_infra2(cls, rectified: bool = True) -> PinholeCamera:
        """Right infrared imager. Rectified: same K as infra1 (common rectified camera), zero distortion;
        raw: Table A-2 right intrinsics and distortion."""
        if rectified:
            return cls.d435i_infra1(rectified=True)
        fx, fy, cx, cy, dist = D435I_RIGHT
        return cls(424, 240, fx, fy, cx, cy, dist)

    @property
    def K(self) -> FloatArray:
        """3x3 intrinsic matrix (pixels)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def is_distorted(self) -> bool:
        return any(k != 0.0 for k in self.distortion)

    # --- distortion on normalised coordinates ---------------------------------------
    def distort(self, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Normalised undistorted (x, y) -> distorted (x_d, y_d) (radtan)."""
        k1, k2, p1, p2 = self.distortion
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + k2 * r2)
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return xd, yd

    def undistort(self, xd: FloatArray, yd: FloatArray, iterations: int = 20) -> tuple[FloatArray, FloatArray]:
        """Distorted normalised (x_d, y_d) -> undistorted (x, y) by fixed-point iteration
        (converges to ~1e-12 for the small D435i coefficients)."""
        xd = np.asarray(xd, dtype=np.float64)
        yd = np.asarray(yd, dtype=np.float64)
        if not self.is_distorted:
            return xd.copy(), yd.copy()
        x, y = xd.copy(), yd.copy()
        for _ in range(iterations):
            ex, ey = self.distort(x, y)
            x = x - (ex - xd)
            y = y - (ey - yd)
        return x, y

    # --- rays and projection --------------------------------------------------------
    def normalized_grid(self) -> tuple[FloatArray, FloatArray]:
        """(H, W) undistorted normalised coordinates (x/z, y/z) of every pixel centre (read-only, cached)."""
        return _grid(self)

    def rays_C(self) -> FloatArray:
        """(H, W, 3) rays in frame C through every pixel centre, scaled to unit z (x/z, y/z, 1).

        A hit at ray parameter t has depth z = t along the optical axis.
        """
        x, y = _grid(self)
        return np.stack([x, y, np.ones_like(x)], axis=-1)

    def project(self, p_C: FloatArray) -> FloatArray:
        """(..., 3) points in frame C (m) -> (..., 2) pixel coordinates (u, v); NaN where z <= 0."""
        p = np.asarray(p_C, dtype=np.float64)
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(z > 0, p[..., 0] / z, np.nan)
            y = np.where(z > 0, p[..., 1] / z, np.nan)
        if self.is_distorted:
            x, y = self.distort(x, y)
        return np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=-1)

    def backproject(self, u: FloatArray, v: FloatArray, z: FloatArray) -> FloatArray:
        """Pixel coordinates (u, v) and depth z (m, along the optical axis) -> (..., 3) points in frame C."""
        u, v, z = np.broadcast_arrays(
            np.asarray(u, np.float64), np.asarray(v, np.float64), np.asarray(z, np.float64)
        )
        x, y = self.undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy)
        return np.stack([x * z, y * z, z], axis=-1)

    def camera_info_fields(self, baseline_m: float = 0.0) -> dict[str, Any]:
        """sensor_msgs/CameraInfo fields (ROS 1 capitalisation in lower case: d, k, r, p).

        ``baseline_m`` > 0 for the right imager of a rectified pair: P[0, 3] = Tx = -fx * baseline,
        as realsense-ros and the ROS stereo convention publish it.
        """
        k1, k2, p1, p2 = self.distortion
        return {
            "width": self.width,
            "height": self.height,
            "distortion_model": "plumb_bob",
            "d": [k1, k2, p1, p2, 0.0],
            "k": [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0],
            "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "p": [self.fx, 0.0, self.cx, -self.fx * baseline_m, 0.0, self.fy, self.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly intrinsics (for the static truth)."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "distortion_model": "radtan",
            "distortion": list(self.distortion),
        }


@functools.lru_cache(maxsize=16)
def _grid(cam: PinholeCamera) -> tuple[FloatArray, FloatArray]:
    u = np.arange(cam.width, dtype=np.float64)
    v = np.arange(cam.height, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)
    x, y = cam.undistort((uu - cam.cx) / cam.fx, (vv - cam.cy) / cam.fy)
    x.setflags(write=False)
    y.setflags(write=False)
    return x, y


#: RealSense D435i left infrared / depth intrinsics at 424x240 (Table A-2), rectified
D435I_DEPTH = PinholeCamera.d435i_infra1()

#: distortion models whose first four coefficients are (k1, k2, p1, p2); "" counts as plumb_bob
DISTORTION_MODELS = ("plumb_bob", "rational_polynomial", "radtan")


@dataclass(frozen=True)
class CameraInfo:
    """A parsed sensor_msgs/CameraInfo: image size, 3x3 ``K`` and the distortion coefficients
    ``D`` in effect (OpenCV order; empty: none)."""

    width: int
    height: int
    K: FloatArray
    D: FloatArray
    distortion_model: str

    def pinhole(self) -> PinholeCamera:
        """The pinhole model: K and the first four coefficients of D (none if fewer than four)."""
        dist = tuple(float(x) for x in self.D[:4]) if self.D.size >= 4 else (0.0,) * 4
        K = self.K
        return PinholeCamera(self.width, self.height, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                             dist)  # type: ignore[arg-type]


def parse_camera_info(
    msg: Any, *, lenient: bool = False, path: str | PathLike[str] | None = None, topic: str | None = None
) -> CameraInfo:
    """A decoded sensor_msgs/CameraInfo (ROS 2 ``k``/``d`` or ROS 1 ``K``/``D``) -> :class:`CameraInfo`.

    Strict (the default): the distortion model must be one of :data:`DISTORTION_MODELS`
    (an empty one is plumb_bob), K finite with fx, fy > 0, and D 0, 4, 5, 8, 12 or 14 finite
    values (what OpenCV takes); anything else raises :class:`~mavtool.errors.BadInput`
    naming ``path`` and ``topic``.

    Lenient (``lenient=True``, for the depth camera of synthetic and detection logs, whose
    intrinsics the caller checks itself): an unknown distortion model, or fewer than four
    coefficients, is taken as undistorted, nothing else is checked, and a message without
    usable K / D / size raises the numpy or attribute error unchanged.
    """
    try:
        K = np.asarray(getattr(msg, "k", None) if hasattr(msg, "k") else getattr(msg, "K", None),
                       dtype=np.float64).reshape(3, 3)
        D = np.asarray(getattr(msg, "d", None) if hasattr(msg, "d") else getattr(msg, "D", ()), dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        if lenient:
            raise
        raise BadInput(path, "camera_info has no 3x3 intrinsics (K) and distortion (D)", topic) from exc
    model = str(getattr(msg, "distortion_model", "") or "plumb_bob")
    if lenient:
        if model not in DISTORTION_MODELS or D.size < 4:
            D = np.zeros(0)
        return CameraInfo(int(msg.width), int(msg.height), K, D, model)
    if model not in DISTORTION_MODELS:
        raise BadInput(path, f"distortion model {model!r} is not supported (plumb_bob / rational_polynomial)", topic)
    if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0):
        raise BadInput(path, "camera_info has no valid intrinsics (K)", topic)
    if D.size not in (0, 4, 5, 8, 12, 14) or not np.all(np.isfinite(D)):
        raise BadInput(path, f"camera_info distortion D has {D.size} values (OpenCV takes 4, 5, 8, 12 or 14 finite ones)",
                       topic)
    return CameraInfo(int(getattr(msg, "width", 0)), int(getattr(msg, "height", 0)), K, D, model)
