"""T_M_C from the inputs of a calibration log: frame rejection, per-frame Eq. A-3, online and batch estimates.

The inputs are read by :func:`mavtool.calib.mocap.read_calib_inputs`; the estimators are in
:mod:`mavtool.calib.mocap_estimate` and the floor check in :mod:`mavtool.calib.mocap_floor`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.calib.mocap import CalibInputs, CalibMocapParams, read_calib_inputs
from mavtool.calib.mocap_estimate import (
    BatchResult,
    OnlineResult,
    batch_estimate,
    online_estimate,
    per_frame_T_M_C,
    stats,
)
from mavtool.calib.mocap_floor import FloorCheck, floor_check
from mavtool.diagnostics import collect_numeric_warnings
from mavtool.errors import BadInput
from mavtool.geometry import FloatArray
from mavtool.lie import interpolate_poses

#: the thesis / default parameters
DEFAULT_PARAMS = CalibMocapParams()


@dataclass(frozen=True)
class CalibMocapResult:
    """The calibration and its diagnostics."""

    batch: BatchResult
    online: OnlineResult
    frames_total: int
    frames_used: int
    rejected: dict[str, int]
    used_index: np.ndarray
    """(frames_used,) indices of the accepted frames in the image sequence."""
    reprojection_px: FloatArray
    """(frames_used,) reprojection RMS of the accepted frames."""
    T_M_C_frames: FloatArray
    """(frames_used, 4, 4) per-frame measurements."""
    T_W_M_frames: FloatArray
    T_W_C_pattern: FloatArray
    """(frames_used, 4, 4) camera poses from the pattern: T_W_L T_L_P (T_C_P)^-1."""
    floor: FloorCheck | None
    pattern: str
    params: CalibMocapParams
    warnings: tuple[str, ...] = ()
    """One-line texts on what makes the result weak (few frames, no floor check, numerics)."""

    def to_dict(self) -> dict[str, Any]:
        online_final = self.online.T[-1]
        return {
            "T_M_C": self.batch.estimate.to_dict(),
            "frames_used": self.frames_used,
            "frames_total": self.frames_total,
            "frames_rejected": self.rejected,
            "reprojection_px": stats(self.reprojection_px),
            "residuals": {
                "translation_m": stats(self.batch.residual_translation_m),
                "rotation_deg": stats(self.batch.residual_rotation_deg),
            },
            "online": {"alpha": self.online.alpha, "T_M_C_final": online_final, "duration_s": float(self.online.t[-1] - self.online.t[0])},
            "floor_check": None if self.floor is None else self.floor.to_dict(),
            "pattern": self.pattern,
            "params": dataclasses.asdict(self.params),
            "warnings": list(self.warnings),
        }



#: fewer accepted frames than this make the batch estimate and its spread weak (a warning)
MIN_GOOD_FRAMES = 10


def estimate(inp: CalibInputs, params: CalibMocapParams = DEFAULT_PARAMS) -> CalibMocapResult:
    """T_M_C from the per-frame measurements: rejection, per-frame Eq. A-3, online and batch.

    ``warnings`` of the result: fewer than :data:`MIN_GOOD_FRAMES` accepted frames, a depth topic
    that gave no floor check, and numpy's RuntimeWarnings (never printed by numpy).

    Raises:
        BadInput: no pattern in any image, no mocap around the image stamps, no frame left.
    """
    numeric: list[str] = []
    with collect_numeric_warnings(numeric, str(inp.path)):
        res = _estimate(inp, params)
    weak: list[str] = []
    if res.frames_used < MIN_GOOD_FRAMES:
        weak.append(f"{inp.path}: only {res.frames_used} of {res.frames_total} frames passed the checks "
                    f"(fewer than {MIN_GOOD_FRAMES}): T_M_C and its spread rest on few measurements")
    if inp.topics.depth is not None and res.floor is None:
        weak.append(f"{inp.path}: no floor check: no depth point within {params.floor_band_m:g} m of z = 0 "
                    "at a frame with mocap")
    return dataclasses.replace(res, warnings=(*weak, *numeric))


def _estimate(inp: CalibInputs, params: CalibMocapParams) -> CalibMocapResult:
    fr = inp.frames
    n = len(fr.t)
    img_topic = inp.topics.image
    T_W_M, ok_m = interpolate_poses(inp.t_mocap, inp.T_W_M, fr.t, params.max_mocap_gap_s)
    T_W_L, ok_l = interpolate_poses(inp.t_landmark, inp.T_W_L, fr.t, params.max_mocap_gap_s)
    gap = params.max_mocap_gap_s
    if not ok_m.any():
        raise BadInput(inp.path, f"mocap missing around the image stamps (no frame has samples within {gap:g} s)", inp.topics.camera_body)
    if not ok_l.any():
        src = inp.topics.landmark_body or ",".join(inp.topics.landmark_markers or ())
        raise BadInput(inp.path, f"landmark mocap missing around the image stamps (no frame has samples within {gap:g} s)", src)
    no_mocap = ~(ok_m & ok_l)
    if not fr.found.any():
        raise BadInput(inp.path, f"no calibration pattern ({inp.pattern}) found in any of the {n} images", img_topic)
    with_pattern = fr.found
    blur = with_pattern & ~no_mocap & (fr.edge_width_px > params.max_edge_width_px)  # found implies mocap
    reproj = with_pattern & ~no_mocap & ~blur & ~(fr.reproj_rms_px <= params.max_reprojection_px)
    use = with_pattern & ~no_mocap & ~blur & ~reproj
    if not use.any():
        raise BadInput(inp.path, "no frame passed the reprojection and blur checks", img_topic)
    idx = np.flatnonzero(use)
    meas = per_frame_T_M_C(T_W_M[idx], T_W_L[idx], inp.T_L_P, fr.T_C_P[idx])
    batch = batch_estimate(meas, params.huber_k)
    online = online_estimate(fr.t[idx], meas, params.alpha)
    T_W_C_pat = T_W_L[idx] @ inp.T_L_P @ np.linalg.inv(fr.T_C_P[idx])
    floor = None
    if inp.depth_points_C:
        T_W_M_d, ok_d = interpolate_poses(inp.t_mocap, inp.T_W_M, inp.depth_t, params.max_mocap_gap_s)
        pts = [p for p, ok in zip(inp.depth_points_C, ok_d, strict=True) if ok]
        if pts:
            floor = floor_check(pts, T_W_M_d[ok_d], batch.estimate.T, params.floor_band_m)
    rejected = {
        "no_pattern": int((~fr.found & ~no_mocap).sum()),
        "no_mocap": int(no_mocap.sum()),
        "blur": int(blur.sum()),
        "reprojection": int(reproj.sum()),
    }
    return CalibMocapResult(
        batch, online, n, len(idx), rejected, idx, fr.reproj_rms_px[idx], meas, T_W_M[idx], T_W_C_pat, floor,
        str(inp.pattern), params,
    )


def calibrate_mocap(path: str | Path, params: CalibMocapParams = DEFAULT_PARAMS, **kwargs: Any) -> CalibMocapResult:
    """Read a calibration log and estimate T_M_C (keyword arguments as :func:`read_calib_inputs`)."""
    return estimate(read_calib_inputs(path, params=params, **kwargs), params)


def write_calibration_yaml(path: str | Path, result: CalibMocapResult) -> None:
    """The calibration as YAML (same keys as the JSON), atomically."""
    import yaml

    from mavtool.io.output import atomic_write, to_jsonable

    with atomic_write(path) as fh:
        fh.write("# mavtool calib-mocap: T_M_C = pose of the camera C in the mocap marker frame M\n")
        yaml.safe_dump(to_jsonable(result.to_dict()), fh, sort_keys=False, default_flow_style=None)
