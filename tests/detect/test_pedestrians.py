"""End to end: ``mavtool synth pedestrians`` (8 s) -> detection -> tracking -> evaluation.

The bounds come from the issue-5 goals and the thesis, not from measured numbers: average
position error <= 0.15 m per walker (goal); velocity error <= 0.25 m/s per walker (goal);
each walker keeps one track id from just before to just after the moment their bearings from
the camera cross (the near walker hides the far one).
"""

from __future__ import annotations

import numpy as np
import pytest

from mavtool.detect.evaluate import evaluate_tracking
from mavtool.detect.run import run_detection
from mavtool.sim.generate import SynthOptions, synthesize
from mavtool.sim.scenarios import get_scenario


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    path = tmp_path_factory.mktemp("ped") / "p.mcap"
    synthesize(get_scenario("pedestrians"), path, SynthOptions(duration_s=8.0, seed=3, show_progress=False))
    return run_detection(path)


def test_pedestrians_are_tracked_within_the_goals(run) -> None:  # type: ignore[no-untyped-def]
    te = evaluate_tracking(run.frames, run.truth)
    s = te.summary()
    assert set(s) == {"1", "2"}
    for oid in ("1", "2"):
        r = s[oid]
        assert r["frames"] + r["misses"] == r["frames_present"]
        assert r["tracked_fraction"] > 0.5  # tracked most of the time
        assert r["position_error"] <= 0.15
    # the crossing: bearings of the walkers from the camera cross (the near one hides the far one)
    stamps = sorted(run.truth)
    cams = {f.stamp_ns: f.p_W_cam for f in run.frames if f.p_W_cam is not None}
    bearing = []
    for ns in stamps:
        tb = run.truth[ns]
        d = tb.p_W[np.argsort(tb.ids)] - cams[ns]
        bearing.append(np.arctan2(d[:, 1], d[:, 0]))
    b = np.asarray(bearing)
    diff = b[:, 0] - b[:, 1]
    cross = np.flatnonzero(np.sign(diff[1:]) != np.sign(diff[:-1]))
    assert len(cross) >= 1
    t_stamp = np.asarray(stamps) * 1e-9
    checked = 0
    for k in cross:
        tc = t_stamp[k]
        for oid in (1, 2):
            t = np.asarray(te.t[oid])
            ids = np.asarray(te.track_id[oid])
            before = ids[(t > tc - 1.0) & (t < tc - 0.2)]
            after = ids[(t > tc + 0.2) & (t < tc + 1.0)]
            if len(before) and len(after):
                checked += 1
                assert before[-1] == after[0], f"walker {oid} changed track id across the crossing at {tc:.2f} s"
    assert checked >= 2  # both walkers tracked on both sides of at least one crossing


def test_pedestrian_velocity_goal(run) -> None:  # type: ignore[no-untyped-def]
    s = evaluate_tracking(run.frames, run.truth).summary()
    assert all(s[oid]["velocity_error"] <= 0.25 for oid in ("1", "2"))
