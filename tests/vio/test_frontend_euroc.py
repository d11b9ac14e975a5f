"""The front end on real stereo images: EuRoC V1_01_easy_micro (skips without ../shared/data)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml

from mavtool.camera import PinholeCamera
from mavtool.vio.frontend import StereoFrontEnd
from mavtool.vio.frontend_params import FrontEndParams
from mavtool.vio.undistort import CameraModel


def _sensor(path: Path) -> tuple[CameraModel, np.ndarray]:
    """Camera model and T_B_C of an EuRoC cam sensor.yaml (its %YAML:1.0 line is not YAML 1.1)."""
    doc = yaml.safe_load("\n".join(path.read_text().splitlines()[1:]))
    fx, fy, cx, cy = doc["intrinsics"]
    w, h = doc["resolution"]
    cam = PinholeCamera(int(w), int(h), fx, fy, cx, cy)
    coeffs = tuple(float(c) for c in doc["distortion_coefficients"])
    return CameraModel(cam, "radtan", coeffs), np.array(doc["T_BS"]["data"], np.float64).reshape(4, 4)  # type: ignore[arg-type]


def test_euroc_stationary_frames_keep_100_stereo_features(shared_data: Path) -> None:
    mav = shared_data / "euroc" / "V1_01_easy_micro" / "mav0"
    left, T_B_C1 = _sensor(mav / "cam0" / "sensor.yaml")
    right, T_B_C2 = _sensor(mav / "cam1" / "sensor.yaml")
    T_C2_C1 = np.linalg.inv(T_B_C2) @ T_B_C1
    names = sorted(p.name for p in (mav / "cam0" / "data").glob("*.png"))[:10]
    # 752 x 480 images: a 5 x 6 grid (cells of ~125 x 96 px; the room's walls are weakly textured
    # and a 4 x 5 grid's 200 candidates leave ~100 stereo matches; 6 to 10 per cell, the 424 x 240
    # defaults of 3 to 5 give too few at this resolution)
    fe = StereoFrontEnd(left, right, T_C2_C1, FrontEndParams(grid_rows=5, grid_cols=6, min_per_cell=6, max_per_cell=10))
    first = None
    for name in names:
        l_img = cv2.imread(str(mav / "cam0" / "data" / name), cv2.IMREAD_GRAYSCALE)
        r_img = cv2.imread(str(mav / "cam1" / "data" / name), cv2.IMREAD_GRAYSCALE)
        f = fe.process(l_img, r_img, int(name[:-4]) * 1e-9, np.eye(3))  # the MAV stands on the ground
        assert len(f.ids) >= 100
        # ~11 cm baseline along x: right points lie left of their left ones (positive disparity)
        assert np.median(f.xy_left[:, 0] - f.xy_right[:, 0]) > 0
        if first is None:
            first = f
    assert first is not None
    # standing still: most first-frame features survive all ten frames at the same place
    common, i0, i1 = np.intersect1d(first.ids, f.ids, return_indices=True)
    assert len(common) > 0.8 * len(first.ids)
    assert np.median(np.linalg.norm(first.uv_left[i0] - f.uv_left[i1], axis=1)) < 0.5
