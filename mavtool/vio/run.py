"""The VIO over a stream of stereo pairs and an IMU record: front end + MSCKF -> :class:`VioResult`.

Pairs come stamped in the camera clock; the filter runs in the IMU clock (``t + time_shift``,
:mod:`mavtool.vio.calibration`). The filter starts at the initial state's time: pairs before
it are skipped (counted in ``init["skipped_frames"]``), and so are pairs after the last IMU
sample. Static initialisation (no ``init`` given) starts at the beginning of the first still
window, where the IMU has not moved yet.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from mavtool.errors import BadInput
from mavtool.progress import progress
from mavtool.vio.calibration import StereoCalibration
from mavtool.vio.feature_motion import fixed_fraction
from mavtool.vio.frontend import StereoFrontEnd
from mavtool.vio.msckf import Initial, Msckf
from mavtool.vio.params import VioParams
from mavtool.vio.propagate import ImuSamples
from mavtool.vio.result import Reset, VioResult
from mavtool.vio.static_init import static_init

Pair = tuple[float, NDArray[np.uint8], NDArray[np.uint8]]

#: a warning when more than this fraction of the tracked features stays put while the camera turns
STUCK_FEATURE_FRACTION = 0.3


def static_initial(imu: ImuSamples, params: VioParams) -> Initial:
    """:func:`~mavtool.vio.static_init.static_init`, dated at the start of the still window."""
    si = static_init(imu, params.imu)
    t0 = float(np.asarray(imu.t)[si.window[0]])
    return Initial(dataclasses.replace(si.state, t=t0), si.P0, "static")


def run_vio(
    pairs: Iterable[Pair],
    imu: ImuSamples,
    calib: StereoCalibration,
    params: VioParams | None = None,
    *,
    init: Initial | None = None,
    n_pairs: int | None = None,
    show_progress: bool = False,
) -> VioResult:
    """Run the stereo VIO (docs/methods.md §9) over ``pairs`` ``(t_cam [s], left, right)``.

    ``init``: the initial state; None: static initialisation from the IMU (BadInput without a
    still window). Returns one estimate per processed pair.
    """
    params = params or VioParams()
    initial = init if init is not None else static_initial(imu, params)
    front = StereoFrontEnd(calib.left, calib.right, calib.T_C2_C1, params.frontend)
    filt = Msckf(calib, params, initial)
    t_imu_end = float(np.asarray(imu.t)[-1])
    rows: dict[str, list[object]] = {k: [] for k in ("t", "R", "p", "v", "bg", "ba", "cp", "cv", "fe", "fi",
                                                     "tracked", "used", "gated", "zupt")}
    resets: list[Reset] = []
    skipped = late = stuck_frames = 0
    for t_cam, left, right in progress(pairs, length=n_pairs, label="vio", enabled=show_progress):
        t = float(t_cam) + calib.time_shift
        if t < initial.state.t:
            skipped += 1
            continue
        if t > t_imu_end:
            late += 1
            continue
        tic = time.perf_counter()
        R_C0_C1 = filt.camera_rotation(filt.propagate(imu, t))
        t_prop = time.perf_counter()
        frame = front.process(left, right, t, R_C0_C1)
        t_front = time.perf_counter()
        fixed = fixed_fraction(frame, R_C0_C1, calib.left.focal)
        stuck_frames += int(fixed is not None and fixed > STUCK_FEATURE_FRACTION)
        rep = filt.step(frame, imu, 1e3 * (t_prop - tic))
        if rep.reset:
            resets.append(Reset(len(rows["t"]), t, rep.reset))
        x = filt.x
        for k, val in (("t", t), ("R", x.R), ("p", x.p), ("v", x.v), ("bg", x.b_g), ("ba", x.b_a),
                       ("cp", filt.pose_covariance()), ("cv", filt.velocity_covariance()),
                       ("fe", 1e3 * (t_front - t_prop)), ("fi", rep.filter_ms), ("tracked", frame.ids.size),
                       ("used", rep.used), ("gated", rep.gated), ("zupt", rep.zupt)):
            rows[k].append(val)
    if not rows["t"]:
        raise BadInput(None, "no stereo pair falls inside the IMU record after the initial state "
                             f"(t0 = {initial.state.t:.6f} s, IMU ends at {t_imu_end:.6f} s)")
    warnings: list[str] = []
    n = len(rows["t"])
    if stuck_frames > 0.2 * n:
        warnings.append(f"in {stuck_frames} of {n} frames more than {STUCK_FEATURE_FRACTION:.0%} of the features "
                        "did not move while the camera turned: a pattern fixed to the camera (the D435 emitter's "
                        "dots?) dominates the image; switch the emitter off for VIO")
    if late:
        warnings.append(f"{late} stereo pairs after the end of the IMU record were not processed")

    def arr(k: str, dtype: type = np.float64) -> NDArray:
        return np.asarray(rows[k], dtype=dtype)

    return VioResult(
        t=arr("t"), R_W_I=arr("R"), p_W_I=arr("p"), v_W=arr("v"), b_g=arr("bg"), b_a=arr("ba"),
        cov_pose=arr("cp"), cov_vel=arr("cv"), front_end_ms=arr("fe"), filter_ms=arr("fi"),
        tracked=arr("tracked", np.int64), used=arr("used", np.int64), gated=arr("gated", np.int64),
        zupt=arr("zupt", bool), resets=tuple(resets),
        init={"method": initial.method, "t": initial.state.t, "skipped_frames": skipped},
        warnings=tuple(warnings), params=params,
    )
