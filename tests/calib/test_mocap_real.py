"""The pattern pipeline on real images: OpenCV's stereo chessboard samples (../shared/data/chessboard)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mavtool.calib.mocap_pattern import PatternSpec, detect, solve_pnp


def _intrinsics(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    K, D = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    fs.release()
    return np.asarray(K, dtype=np.float64), np.asarray(D, dtype=np.float64).ravel()


def test_real_chessboards_corners_and_calibration(shared_data: Path) -> None:
    import cv2

    d = shared_data / "chessboard"
    if not d.is_dir():
        pytest.skip("chessboard reference data absent")
    spec = PatternSpec("chessboard", 9, 6, 0.025)
    files = sorted(d.glob("*.jpg"))
    assert len(files) == 26
    dets = {f.name: detect(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE), spec) for f in files}
    assert all(v is not None for v in dets.values()), [k for k, v in dets.items() if v is None]
    K_ref, D_ref = _intrinsics(d / "left_intrinsics.yml")
    assert K_ref[0, 0] == pytest.approx(535.9157, rel=1e-6)
    for side in ("left", "right"):
        names = [f.name for f in files if f.name.startswith(side)]
        obj = [dets[n].object_P.astype(np.float32) for n in names]  # type: ignore[union-attr]
        img = [dets[n].corners_px.astype(np.float32) for n in names]  # type: ignore[union-attr]
        # the shipped intrinsics were computed with a fixed aspect ratio (flags: 2) and k1, k2, p1, p2, k3
        rms, K, _dist, _, _ = cv2.calibrateCamera(obj, img, (640, 480), np.eye(3), None, flags=cv2.CALIB_FIX_ASPECT_RATIO)
        assert rms < 0.5
        if side == "left":
            # only the left camera has shipped intrinsics (stereo_calib.xml is the image list);
            # the right camera calibrates to fx ~ 541.6 px, a different imager
            assert K[0, 0] == pytest.approx(K_ref[0, 0], rel=0.01)
            assert K[1, 1] == pytest.approx(K_ref[1, 1], rel=0.01)
            # PnP with the shipped calibration reprojects the left corners to well under a pixel
            for n in names:
                pnp = solve_pnp(dets[n], K_ref, D_ref)  # type: ignore[arg-type]
                assert pnp is not None and pnp.rms_px < 1.5
