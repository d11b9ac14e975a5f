"""io.truth: the static truth written as metadata record and sidecar, read back from either."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mavtool.io import truth
from mavtool.io.log import open_log
from mavtool.io.writer import LogWriter

DOC = {"seed": 7, "T_M_C": np.eye(4), "nan": float("nan"), "name": "imu-static"}
#: the document as JSON types, written out by hand
PLAIN = {"seed": 7, "T_M_C": [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
         "nan": None, "name": "imu-static"}


def _log(path: Path, fmt: str, with_record: bool) -> None:
    with LogWriter(path, fmt) as w:  # type: ignore[arg-type]
        w.add_topic("/x", "std_msgs/msg/String")
        w.write("/x", 1, _string("a"))
        if with_record:
            truth.write_metadata(w, DOC)


def _string(text: str) -> object:
    from mavtool.io.serialize import TYPESTORE

    return TYPESTORE.types["std_msgs/msg/String"](data=text)


def test_record_and_sidecar_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    _log(path, "mcap", with_record=True)
    side = truth.write_sidecar(path, DOC)
    assert side == tmp_path / "a.mcap.truth.json" and json.loads(side.read_text()) == PLAIN
    with open_log(path) as log:
        assert log.metadata()["mavtool.truth"] == {"json": json.dumps(PLAIN, sort_keys=True)}
        side.write_text('{"seed": 8}')  # the record comes first
        assert truth.read_truth(log, path) == PLAIN


def test_sidecar_when_there_is_no_record(tmp_path: Path) -> None:
    path = tmp_path / "b.bag"
    _log(path, "ros1", with_record=False)  # ROS 1 bags hold no metadata
    with open_log(path) as log:
        assert truth.read_truth(log, path) is None
        truth.sidecar_path(path).write_text("{not json")
        assert truth.read_truth(log, path) is None
        truth.write_sidecar(path, DOC)
        assert truth.read_truth(log, path) == PLAIN
