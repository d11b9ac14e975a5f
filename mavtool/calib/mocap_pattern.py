"""Calibration patterns on the landmark: corner detection, sharpness, PnP (App. A-3).

Pattern frame P (OpenCV's object points): origin at the first inner corner, x along the
pattern's columns, y along its rows, z = x cross y (into the board for a board seen from
the front). Lengths in metres, pixels with the ROS / OpenCV centre-of-pixel convention.

Chessboards: ``cv2.findChessboardCorners`` then ``cv2.cornerSubPix``. A chessboard whose
inner-corner counts have an odd sum (e.g. 9 x 6) is not symmetric under a half turn, but
OpenCV may report its corners in either of the two orders; the order is fixed here by the
colour of the square between the first four corners (dark in P's convention; the
square at board index (1, 1) when (0, 0) is the top-left square). ChArUco boards (corner
ids from the ArUco markers) go through ``cv2.aruco.CharucoDetector``.

Motion blur: :func:`edge_width_px` measures the width (px) of the pattern's black-white
transitions in the worst of four directions: contrast / steepest gradient along 0, 45, 90
and 135 deg within the corners' bounding box. An edge box-filtered over one pixel reads
~2 px; a motion blur of k px along one direction reads ~k px there. Frames above a
threshold are rejected by the caller. (``cv2.estimateChessboardSharpness`` averages over
both edge directions and barely sees a one-directional blur.)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from mavtool.errors import ParamError
from mavtool.geometry import FloatArray, se3
from mavtool.params import Params

#: the cv2.aruco predefined dictionaries a ChArUco board may use
ARUCO_DICTIONARIES: tuple[str, ...] = (
    *(f"DICT_{b}X{b}_{n}" for b in (4, 5, 6, 7) for n in (50, 100, 250, 1000)),
    "DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9", "DICT_APRILTAG_36h10",
    "DICT_APRILTAG_36h11", "DICT_ARUCO_MIP_36h12",
)

PATTERN_FORMAT = "chessboard:COLSxROWS:SQUARE_M or charuco:COLSxROWS:SQUARE_M:MARKER_M[:DICT]"


@dataclass(frozen=True)
class PatternSpec(Params):
    """A planar pattern: kind 'chessboard' or 'charuco', inner corners cols x rows, square (m).

    For ChArUco, ``cols`` x ``rows`` are the squares of the board (at least 6 inner corners,
    the fewest the detector takes), ``marker_m`` the marker side (0 < marker < square) and
    ``dictionary`` the cv2.aruco dictionary name (:data:`ARUCO_DICTIONARIES`). Counts are at
    most 1000 a side, sizes positive metres.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "cols": "[2, 1000]",
        "rows": "[2, 1000]",
        "square_m": "> 0",
        "marker_m": ">= 0",
    }

    kind: Literal["chessboard", "charuco"] = "chessboard"
    cols: int = 9
    rows: int = 6
    square_m: float = 0.06
    marker_m: float = 0.0
    dictionary: str = "DICT_4X4_50"

    def check(self) -> None:
        if self.kind == "charuco":
            self.require((self.cols - 1) * (self.rows - 1) >= 6, "cols",
                         f"a ChArUco board of {self.cols}x{self.rows} squares has fewer than 6 inner corners")
            self.require(0 < self.marker_m < self.square_m, "marker_m",
                         f"a ChArUco marker must be > 0 and smaller than the square ({self.square_m:g} m)")
            self.require(self.dictionary in ARUCO_DICTIONARIES, "dictionary",
                         "must be a cv2.aruco dictionary: " + ", ".join(ARUCO_DICTIONARIES[:4]) + ", ...")

    @classmethod
    def parse(cls, text: str) -> PatternSpec:
        """'chessboard:COLSxROWS:SQUARE_M' or 'charuco:COLSxROWS:SQUARE_M:MARKER_M[:DICT]'.

        Raises:
            ParamError (a ValueError): malformed text (key ``pattern``) or a value out of range
            (the field's key, e.g. ``cols``).
        """
        parts = text.split(":")
        kind = parts[0].lower()
        try:
            cols, rows = (int(v) for v in parts[1].lower().split("x"))
            square = float(parts[2])
            if kind == "chessboard" and len(parts) == 3:
                args: tuple[Any, ...] = ("chessboard", cols, rows, square)
            elif kind == "charuco" and len(parts) in (4, 5):
                args = ("charuco", cols, rows, square, float(parts[3]), parts[4] if len(parts) == 5 else "DICT_4X4_50")
            else:
                raise ValueError
        except (IndexError, ValueError) as exc:
            raise ParamError("pattern", text, f"expected {PATTERN_FORMAT}") from exc
        return cls(*args)

    def __str__(self) -> str:
        if self.kind == "charuco":
            return f"charuco:{self.cols}x{self.rows}:{self.square_m:g}:{self.marker_m:g}:{self.dictionary}"
        return f"chessboard:{self.cols}x{self.rows}:{self.square_m:g}"

    def object_points(self) -> FloatArray:
        """(cols * rows, 3) chessboard corners in P (m), row-major as OpenCV orders them."""
        j, i = np.mgrid[0 : self.rows, 0 : self.cols]
        return np.stack([i.ravel() * self.square_m, j.ravel() * self.square_m, np.zeros(i.size)], axis=1)


@dataclass(frozen=True)
class Detection:
    """Corners of one image: pixels (n, 2), their pattern points (n, 3) in P (m), edge width (px)."""

    corners_px: FloatArray
    object_P: FloatArray
    sharpness_px: float


def _fix_order(img: NDArray[np.uint8], corners: FloatArray, spec: PatternSpec) -> FloatArray:
    """Corners (rows*cols, 2) in the order whose first square (between corners 0, 1, cols, cols+1) is dark."""
    if (spec.cols + spec.rows) % 2 == 0:
        return corners  # symmetric board: the order cannot be told from the colours
    c = corners.reshape(spec.rows, spec.cols, 2)

    def square_mean(q: FloatArray) -> float:
        centre = q.mean(axis=0)
        # sample the square's inner half (bilinear-free nearest pixels are enough for a colour test)
        pts = centre + 0.25 * (q - centre)
        pts = np.vstack([pts, centre[None]])
        u = np.clip(np.rint(pts[:, 0]).astype(int), 0, img.shape[1] - 1)
        v = np.clip(np.rint(pts[:, 1]).astype(int), 0, img.shape[0] - 1)
        return float(img[v, u].mean())

    first = square_mean(np.stack([c[0, 0], c[0, 1], c[1, 0], c[1, 1]]))
    last = square_mean(np.stack([c[-1, -1], c[-1, -2], c[-2, -1], c[-2, -2]]))
    return corners if first <= last else corners[::-1].copy()


def detect_chessboard(img: NDArray[np.uint8], spec: PatternSpec, refine: bool = True) -> Detection | None:
    """Chessboard corners of a grey image (H, W) uint8, sub-pixel refined; None when not found."""
    import cv2

    size = (spec.cols, spec.rows)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(img, size, flags=flags)
    if not ok or corners is None:
        return None
    if refine:
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
        # search window of about a third of a square, at least 2 px
        d = np.linalg.norm(np.diff(corners.reshape(spec.rows, spec.cols, 2), axis=1), axis=-1)
        half = int(np.clip(np.floor(0.35 * float(np.median(d))), 2, 11))
        corners = cv2.cornerSubPix(img, corners, (half, half), (-1, -1), crit)
    c = _fix_order(img, corners.reshape(-1, 2).astype(np.float64), spec)
    return Detection(c, spec.object_points(), edge_width_px(img, c))


def edge_width_px(img: NDArray[np.uint8], corners_px: FloatArray) -> float:
    """Worst-direction edge width (px) of the pattern inside the corners' bounding box.

    Width along a direction = (p98 - p2 of the intensities) / (p99.5 of |directional derivative|),
    with central differences along x, y and both diagonals (diagonal steps scaled by 1/sqrt 2).
    """
    lo = np.floor(corners_px.min(axis=0)).astype(int)
    hi = np.ceil(corners_px.max(axis=0)).astype(int) + 1
    a = img[max(lo[1], 0) : min(hi[1], img.shape[0]), max(lo[0], 0) : min(hi[0], img.shape[1])].astype(np.float64)
    if a.shape[0] < 5 or a.shape[1] < 5:
        return float("nan")
    contrast = float(np.percentile(a, 98) - np.percentile(a, 2))
    r2 = np.sqrt(2.0)
    grads = [
        (a[1:-1, 2:] - a[1:-1, :-2]) / 2.0,
        (a[2:, 1:-1] - a[:-2, 1:-1]) / 2.0,
        (a[2:, 2:] - a[:-2, :-2]) / (2.0 * r2),
        (a[2:, :-2] - a[:-2, 2:]) / (2.0 * r2),
    ]
    steep = np.array([np.percentile(np.abs(g), 99.5) for g in grads])
    if contrast <= 0 or np.any(steep <= 0):
        return float("inf")
    return float(contrast / steep.min())


def detect_charuco(img: NDArray[np.uint8], spec: PatternSpec) -> Detection | None:
    """ChArUco corners (at least 6) with their board points; None when too few are found."""
    import cv2

    aruco = cv2.aruco
    dictionary = aruco.getPredefinedDictionary(getattr(aruco, spec.dictionary))
    board = aruco.CharucoBoard((spec.cols, spec.rows), spec.square_m, spec.marker_m, dictionary)
    corners, ids, _, _ = aruco.CharucoDetector(board).detectBoard(img)
    if ids is None or len(ids) < 6:
        return None
    obj = np.asarray(board.getChessboardCorners(), dtype=np.float64)[np.asarray(ids, dtype=np.intp).ravel()]
    c = corners.reshape(-1, 2).astype(np.float64)
    return Detection(c, obj, edge_width_px(img, c))


def detect(img: NDArray[np.uint8], spec: PatternSpec) -> Detection | None:
    """Corners of ``spec`` in a grey image, or None."""
    if spec.kind == "charuco":
        return detect_charuco(img, spec)
    return detect_chessboard(img, spec)


@dataclass(frozen=True)
class PnpResult:
    """T_C_P (4, 4): pattern in camera; per-corner reprojection errors (n,) px and their RMS."""

    T_C_P: FloatArray
    errors_px: FloatArray
    rms_px: float


def solve_pnp(det: Detection, K: FloatArray, dist: FloatArray) -> PnpResult | None:
    """cv2.solvePnP (iterative, Levenberg-Marquardt) with intrinsics K (3, 3) and OpenCV
    distortion ``dist``; None when it fails or puts the pattern behind the camera."""
    import cv2

    obj = det.object_P.astype(np.float64)
    img = det.corners_px.astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok or tvec[2, 0] <= 0:
        return None
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    err = np.linalg.norm(proj.reshape(-1, 2) - img, axis=1)
    R, _ = cv2.Rodrigues(rvec)
    T = se3(np.asarray(R, dtype=np.float64), np.asarray(tvec, dtype=np.float64).ravel())
    return PnpResult(T, np.asarray(err, dtype=np.float64), float(np.sqrt(np.mean(err**2))))
