"""Parameters and checked inputs shared by vio-eval and the report (mavtool.metrics.eval_inputs)."""

from __future__ import annotations

import pytest

from mavtool.errors import UsageError
from mavtool.metrics.eval_inputs import frames_for_unstamped, key_spelling, option_spelling, resolve_params
from mavtool.metrics.trajectory_eval import EvalParams


def test_resolve_params_flags_over_the_document_and_the_frame_delta() -> None:
    p, given = resolve_params({"align": "sim3", "rpe_unit": "f"}, "e.yaml")
    assert (p.align, p.rpe_unit, p.rpe_delta, given) == ("sim3", "f", 1, frozenset({"align", "rpe_unit"}))
    p, given = resolve_params({"rpe_unit": "f"}, "e.yaml", {"rpe_unit": "m", "align": None})
    assert (p.rpe_unit, p.rpe_delta, given) == ("m", 0.5, frozenset({"rpe_unit"}))
    p, given = resolve_params(None, None, {"rpe_unit": "f", "max_diff": 0.02})
    assert (p.rpe_unit, p.rpe_delta, p.max_diff, given) == ("f", 1.0, 0.02, frozenset({"rpe_unit", "max_diff"}))


@pytest.mark.parametrize(("spell", "seconds", "fraction", "note"), [
    (option_spelling,
     "/d/{x}.txt has no stamps (KITTI without times), so RPE cannot go by seconds: give --gt-times, or --rpe-unit f"
     " (frames) or m (metres)",
     "/d/{x}.txt has no stamps (KITTI without times), so RPE goes by frames, and --rpe-delta 2.5 is not a whole"
     " number of frames: give a whole --rpe-delta, or --gt-times for seconds",
     "/d/{x}.txt has no stamps (KITTI without times): RPE over 3 frames (--rpe-unit f); give --gt-times for RPE in"
     " seconds"),
    (key_spelling,
     "/d/{x}.txt has no stamps (KITTI without times), so RPE cannot go by seconds: give gt_times, or rpe_unit f"
     " (frames) or m (metres)",
     "/d/{x}.txt has no stamps (KITTI without times), so RPE goes by frames, and rpe_delta 2.5 is not a whole"
     " number of frames: give a whole rpe_delta, or gt_times for seconds",
     "/d/{x}.txt has no stamps (KITTI without times): RPE over 3 frames (rpe_unit f); give gt_times for RPE in"
     " seconds"),
])
def test_unstamped_ground_truth_messages_name_each_callers_parameters(spell, seconds: str, fraction: str, note: str) -> None:
    gt = "/d/{x}.txt"  # a brace in a file name is not a parameter to spell
    with pytest.raises(UsageError) as exc:
        frames_for_unstamped(EvalParams(), frozenset({"rpe_unit"}), gt, spell)
    assert str(exc.value) == seconds
    with pytest.raises(UsageError) as exc:
        frames_for_unstamped(EvalParams(rpe_delta=2.5), frozenset({"rpe_delta"}), gt, spell)
    assert str(exc.value) == fraction
    p, said = frames_for_unstamped(EvalParams(rpe_delta=3.0), frozenset({"rpe_delta"}), gt, spell)
    assert (p.rpe_unit, p.rpe_delta, said) == ("f", 3.0, note)
    p, said = frames_for_unstamped(EvalParams(rpe_unit="m"), frozenset({"rpe_unit"}), gt, spell)
    assert (p.rpe_unit, said) == ("m", None)
