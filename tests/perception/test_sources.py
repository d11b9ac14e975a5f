"""Inputs of the log run: the depth topic, the camera intrinsics, the pose source."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from mavtool.camera import D435I_DEPTH
from mavtool.errors import BadInput
from mavtool.perception.sources import check_camera

CAM = D435I_DEPTH


def test_unusable_intrinsics_are_bad_input() -> None:
    assert check_camera(CAM, Path("x.mcap"), "/cam/info") is CAM
    for change, msg in (({"fx": 0.0}, "fx=0"), ({"fy": float("nan")}, "fy=nan"), ({"cx": float("inf")}, "cx=inf"),
                        ({"width": 0}, "image size 0x240"), ({"distortion": (0.0, float("nan"), 0.0, 0.0)}, "distortion")):
        cam = dataclasses.replace(CAM, **change)
        with pytest.raises(BadInput) as err:
            check_camera(cam, Path("x.mcap"), "/cam/info")
        assert err.value.topic == "/cam/info" and msg in err.value.problem and "x.mcap" in str(err.value)
    with pytest.raises(BadInput, match=r"x\.mcap: unusable camera intrinsics \(truth metadata\)"):
        check_camera(dataclasses.replace(CAM, fx=-1.0), Path("x.mcap"), "truth metadata")
