"""Parameters of the stereo VIO front end (detection, KLT tracking, stereo matching, RANSAC).

Pixels are pixels of the input images; normalised thresholds are converted from pixels with
the camera's mean focal length.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar, Literal

from mavtool.params import Params


@dataclass(frozen=True)
class FrontEndParams(Params):
    """Stereo front end (docs/methods.md §9.1).

    Attributes:
        grid_rows: rows of the detection grid.
        grid_cols: columns of the detection grid (4 x 5 cells of ~85 x 60 px at 424 x 240).
        min_per_cell: a cell with fewer tracked features than this is topped up by detection.
        max_per_cell: at most this many features per cell after a top-up (strongest response first).
        max_tracked_per_cell: at most this many tracked features per cell, the longest-tracked
            first (0: no limit); tracks crowd where the image content moves to.
        detector: ``"fast"`` (FAST-9 corners, response = FAST score) or ``"gftt"`` (Shi-Tomasi
            minimum eigenvalue, response = that eigenvalue).
        fast_threshold: FAST intensity threshold (grey levels, 0..255).
        gftt_quality: Shi-Tomasi quality level (fraction of the image's strongest eigenvalue).
        min_distance: new features keep at least this distance from tracked ones and from
            each other's detection mask (pixels).
        border: features closer than this to the image border are not detected (pixels).
        klt_window: side of the square Lucas-Kanade window (pixels, odd).
        klt_levels: pyramid levels above the full-resolution image (2: 1/4 resolution on top; with
            the gyro prediction the flow left to find is small, and coarser levels of a 424 x 240
            image lose points at the borders).
        klt_iterations: at most this many Lucas-Kanade iterations per level.
        klt_epsilon: stop a level's iterations below this update (pixels).
        klt_max_error: drop a tracked point whose mean absolute window residual exceeds this
            (grey levels).
        stereo_depths: nominal depths of the right-image initial guesses (m), tried in turn
            for the points not matched yet; a guess is the projection of the left ray at that
            depth into the right camera (3 m, then 1 m for near surfaces, then 10 m).
        epipolar_threshold: largest distance of a right point from the epipolar line of its
            left point (pixels, converted to normalised units with the right camera's focal).
        back_check: also track right -> left and keep matches returning within
            ``back_check_threshold``.
        back_check_threshold: largest left-right-left round-trip error (pixels).
        ransac_threshold: two-point RANSAC inlier threshold: distance from the epipolar line
            (pixels, converted to normalised units).
        ransac_iterations: two-point hypotheses drawn per RANSAC run.
        ransac_seed: seed of the RANSAC sampler (numpy default_rng), for reproducible runs.
        min_ransac_points: below this many temporal matches RANSAC is skipped (all kept).
        still_motion_px: a tracked feature moving less than this between frames counts as still
            (pixels; a pattern fixed to the camera, such as the emitter's dots, stays still).
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "grid_rows": ">= 1",
        "grid_cols": ">= 1",
        "min_per_cell": ">= 0",
        "max_per_cell": ">= 1",
        "max_tracked_per_cell": ">= 0",
        "fast_threshold": "(0, 255]",
        "gftt_quality": "(0, 1)",
        "min_distance": ">= 0",
        "border": ">= 0",
        "klt_window": ">= 3",
        "klt_levels": "[0, 8]",
        "klt_iterations": ">= 1",
        "klt_epsilon": "> 0",
        "klt_max_error": "> 0",
        "stereo_depths": "> 0",
        "epipolar_threshold": "> 0",
        "back_check_threshold": "> 0",
        "ransac_threshold": "> 0",
        "ransac_iterations": ">= 1",
        "ransac_seed": ">= 0",
        "min_ransac_points": ">= 3",
        "still_motion_px": "> 0",
    }

    grid_rows: int = 4
    grid_cols: int = 5
    min_per_cell: int = 3
    max_per_cell: int = 5
    max_tracked_per_cell: int = 8
    detector: Literal["fast", "gftt"] = "fast"
    fast_threshold: int = 10
    gftt_quality: float = 0.01
    min_distance: int = 5
    border: int = 8
    klt_window: int = 15
    klt_levels: int = 2
    klt_iterations: int = 30
    klt_epsilon: float = 0.01
    klt_max_error: float = 30.0
    stereo_depths: tuple[float, ...] = (3.0, 1.0, 10.0)
    epipolar_threshold: float = 1.0
    back_check: bool = True
    back_check_threshold: float = 0.5
    ransac_threshold: float = 1.0
    ransac_iterations: int = 200
    ransac_seed: int = 0
    min_ransac_points: int = 8
    still_motion_px: float = 0.5

    def check(self) -> None:
        """A cell's minimum is at most its maximum; the KLT window is odd; one stereo depth at least."""
        self.require(self.min_per_cell <= self.max_per_cell, "min_per_cell", f"must be <= max_per_cell ({self.max_per_cell})")
        self.require(self.klt_window % 2 == 1, "klt_window", "must be odd")
        self.require(len(self.stereo_depths) >= 1, "stereo_depths", "must name at least one depth")
