"""``mavtool vio``'s library entry point: the stereo VIO over a log's :class:`VioInput`.

Initialisation (``init``): ``"static"`` from the first still window of the IMU
(:func:`mavtool.vio.run.static_initial`); ``"truth"`` from the input's ground-truth state at the
first stereo pair (synthetic logs, EuRoC); ``"auto"``: static when the IMU has a still window in
which the images do not move either, else the truth when the input carries one.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from mavtool.errors import BadInput, ParamError
from mavtool.odometry.sources import VioInput
from mavtool.odometry.stereo_stream import first_of
from mavtool.vio.feature_motion import image_motion
from mavtool.vio.msckf import Initial, initial_from_state
from mavtool.vio.params import VioParams
from mavtool.vio.result import VioResult
from mavtool.vio.run import run_vio, static_initial
from mavtool.vio.state import ImuState

InitMethod = Literal["auto", "static", "truth"]


def truth_initial(inp: VioInput, params: VioParams) -> Initial:
    """The ground-truth state (pose, velocity; biases unknown: zero with their prior stds) at the
    first stereo pair inside both the IMU record and the truth."""
    if inp.truth is None:
        raise BadInput(inp.path, "the input has no ground-truth state to start from", hint="give {init}")
    t_pairs = np.asarray(inp.stereo.stamps, np.float64) + inp.calibration.time_shift
    lo = max(float(inp.imu.t[0]), float(inp.truth.t[0]))
    hi = min(float(inp.imu.t[-1]), float(inp.truth.t[-1]))
    inside = t_pairs[(t_pairs >= lo) & (t_pairs <= hi)]
    if inside.size == 0:
        raise BadInput(inp.path, "no stereo pair lies inside both the IMU record and the ground truth")
    t0 = float(inside[0])
    R, p, v = inp.truth.at(t0)
    return initial_from_state(ImuState(t0, R, np.zeros(3), v, np.zeros(3), p), params, "truth")


def _images_still(inp: VioInput, initial: Initial, params: VioParams) -> float | None:
    """Median image motion (pixels) between the pairs at the start and the end of the still window."""
    cam = np.asarray(inp.stereo.stamps, np.float64) + inp.calibration.time_shift
    t0 = initial.state.t
    i0 = int(np.searchsorted(cam, t0))
    i1 = int(np.searchsorted(cam, t0 + params.imu.still_window))
    if i1 >= cam.size or i1 <= i0:
        return None
    first, last = first_of(inp.stereo.pairs(i0)), first_of(inp.stereo.pairs(i1))
    if first is None or last is None:
        return None
    return image_motion(first[1], last[1], params.frontend)


def choose_initial(inp: VioInput, params: VioParams, init: InitMethod) -> Initial:
    """The initial state for ``init`` (see the module docstring).

    A still window of the IMU counts only when the left images at its start and end agree
    (``imu.still_image_px``): an IMU alone cannot tell rest from flight at constant velocity.
    """
    if init not in ("auto", "static", "truth"):
        raise ParamError("init", init, "one of auto, static, truth")
    if init == "truth":
        return truth_initial(inp, params)
    try:
        initial = static_initial(inp.imu, params)
    except BadInput as exc:
        if init == "auto" and inp.truth is not None:
            return truth_initial(inp, params)
        raise BadInput(inp.path, f"{exc.problem}: the VIO starts from rest (the MAV standing still) or from a "
                                 "ground-truth state", hint="give {init}") from exc
    motion = _images_still(inp, initial, params)
    if motion is None or motion <= params.imu.still_image_px:
        return initial
    if init == "auto" and inp.truth is not None:
        return truth_initial(inp, params)
    raise BadInput(inp.path, f"the IMU looks still from t = {initial.state.t:.3f} s for {params.imu.still_window:g} s "
                             f"but the images move by {motion:.1f} px (flight at constant velocity?): no static "
                             "initialisation", hint="give {init}")


def run_vio_log(inp: VioInput, params: VioParams | None = None, *, init: InitMethod = "auto",
                show_progress: bool = False) -> VioResult:
    """Run the VIO (docs/methods.md §9) over ``inp``'s stereo pairs and IMU record."""
    params = params or VioParams()
    initial = choose_initial(inp, params, init)
    return run_vio(inp.stereo.pairs(), inp.imu, inp.calibration, params, init=initial,
                   n_pairs=int(np.asarray(inp.stereo.stamps).size), show_progress=show_progress)
