"""The gates of a detection run (:func:`mavtool.perception.detection_gates.check_gates`) on runs whose
errors are set by hand: obstacle 7 with a front facade 0.1 m short, a track 0.3 m and 0.2 m/s
off; obstacle 8 present but never tracked."""

from __future__ import annotations

import numpy as np
import pytest

from mavtool.camera import D435I_DEPTH
from mavtool.errors import GateFailed
from mavtool.perception.detection_gates import check_gates
from mavtool.perception.facade_errors import FacadeErrors
from mavtool.perception.obstacle_truth import TruthBoxes
from mavtool.perception.params import ObstacleParams
from mavtool.perception.run import DetectionRun
from mavtool.perception.track_errors import TrackingErrors


def errors_run(truth: bool = True, never_tracked: bool = False) -> DetectionRun:
    run = DetectionRun("x.mcap", "/depth", D435I_DEPTH, "test", "test", ObstacleParams())
    true = np.array([1.5, 0.0, 0.5, -0.5, 2.5, 3.5])  # top, bottom, left, right, front, back
    est = true + np.array([0.0, 0.0, 0.0, 0.0, -0.1, 0.0])
    run.facades = FacadeErrors(t={7: [0.0, 0.1]}, est={7: [est, est]}, true={7: [true, true]})
    te = TrackingErrors()
    for k in range(2):
        te.t.setdefault(7, []).append(0.1 * k)
        te.track_id.setdefault(7, []).append(1)
        te.p_est.setdefault(7, []).append(np.array([3.0, 0.3, 0.5]))
        te.p_true.setdefault(7, []).append(np.array([3.0, 0.0, 0.5]))
        te.v_est.setdefault(7, []).append(np.array([0.2, 0.0, 0.0]))
        te.v_true.setdefault(7, []).append(np.zeros(3))
        te.seen.setdefault(7, []).append(True)
    te.present = {7: 2, 8: 2} if never_tracked else {7: 2}
    run.tracking = te
    if truth:
        run.truth = {0: TruthBoxes(np.array([7]), np.zeros((1, 3)), np.ones((1, 3)), np.eye(3)[None])}
    return run


def test_bounds_above_the_errors_pass() -> None:
    check_gates(errors_run(), max_facade=0.11, max_position=0.31, max_velocity=0.21)
    check_gates(errors_run())  # no gate
    check_gates(errors_run(truth=False))  # no gate, no truth


@pytest.mark.parametrize(("kw", "named"), [
    ({"max_facade": 0.09}, "obstacle 7 front facade 0.100 m > 0.09 m"),
    ({"max_position": 0.29}, "obstacle 7 position error 0.300 m > 0.29 m"),
    ({"max_velocity": 0.19}, "obstacle 7 velocity error 0.200 m/s > 0.19 m/s"),
])
def test_each_bound_below_its_error_fails_naming_it(kw: dict[str, float], named: str) -> None:
    with pytest.raises(GateFailed) as err:
        check_gates(errors_run(), **kw)
    assert str(err.value) == named


def test_an_obstacle_never_tracked_fails_a_tracking_gate() -> None:
    with pytest.raises(GateFailed, match=r"obstacle 8 position error nan m > 1\.0 m"):
        check_gates(errors_run(never_tracked=True), max_position=1.0)
    check_gates(errors_run(never_tracked=True), max_facade=1.0)  # the facades know no obstacle 8


def test_a_gate_without_ground_truth_fails() -> None:
    with pytest.raises(GateFailed, match="no obstacle ground truth"):
        check_gates(errors_run(truth=False), max_velocity=1.0)
