"""Obstacle detection from depth images with the U-depth map (thesis Ch. 5-1, SPEC §4).

``detect_frame(depth, camera, params, T_W_C)`` runs the whole chain (``detect_frames`` for
a batch of frames at once, each stage called once per batch, the same results): U-depth map
(:mod:`.udepth`), points of interest, segments and boxes (:mod:`.segments`), heights,
body-frame cubes, covariances and world frame (:mod:`.cubes`), and
:func:`.ellipsoid.cube_to_ellipsoid` gives the planner's ellipsoids. Tracking the cubes over
frames, and running both over a log, is :mod:`mavtool.perception`.
"""

from mavtool.camera import D435I_DEPTH, R_B_C, PinholeCamera
from mavtool.detect.cubes import Cubes
from mavtool.detect.detector import DepthError, FrameDetections, detect_frame, detect_frames
from mavtool.detect.params import DetectParams

__all__ = [
    "D435I_DEPTH",
    "R_B_C",
    "Cubes",
    "DepthError",
    "DetectParams",
    "FrameDetections",
    "PinholeCamera",
    "detect_frame",
    "detect_frames",
]
