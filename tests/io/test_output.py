"""Atomic outputs: complete or absent, ordinary permissions, JSON without NaN."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from mavtool.io.output import atomic_path, atomic_write, write_json


def test_write_json_converts_numpy_and_nan(tmp_path: Path) -> None:
    p = tmp_path / "sub" / "r.json"
    write_json(p, {"a": np.float64(1.5), "b": np.arange(3), "c": float("nan"), "d": (np.int64(2), np.bool_(True))})
    assert json.loads(p.read_text()) == {"a": 1.5, "b": [0, 1, 2], "c": None, "d": [2, True]}
    mask = os.umask(0)
    os.umask(mask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~mask


def test_failed_write_leaves_nothing(tmp_path: Path) -> None:
    p = tmp_path / "r.txt"
    p.write_text("old")
    with pytest.raises(RuntimeError), atomic_write(p) as fh:
        fh.write("half")
        raise RuntimeError("boom")
    assert p.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r.txt"]
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "x.png") as tmp:
        tmp.write_bytes(b"partial")
        raise RuntimeError("boom")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r.txt"]
