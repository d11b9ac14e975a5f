"""write_outputs: summary.json in the canonical bytes, junit.xml, the writers present."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from mavtool.report.document import dumps
from mavtool.report.pipeline import write_outputs

SUMMARY = {"protocol": {"mavtool_version": "0", "evaluations": {}}, "tasks": [], "aggregates": [],
           "gates": [{"expr": "a.b.c.d > 1", "metric": "a.b.c.d:mean", "value": 2.0, "threshold": 1.0, "op": ">",
                      "passed": False, "message": "a.b.c.d:mean = 2 > 1"}]}


def test_summary_and_junit_written(tmp_path: Path) -> None:
    out = write_outputs(SUMMARY, tmp_path / "out")
    text = (tmp_path / "out" / "summary.json").read_text()
    assert text == dumps(SUMMARY) and json.loads(text) == SUMMARY
    assert "<failure" in (tmp_path / "out" / "junit.xml").read_text()
    assert {p.name for p in out.paths} >= {"summary.json", "junit.xml"}
    for modules, name in ((("mavtool.report.markdown",), "report.md"),
                          (("mavtool.report.html", "mavtool.report.plots"), "report.html")):
        present = all(importlib.util.find_spec(m) is not None for m in modules)
        assert (tmp_path / "out" / name).exists() == present
        assert any(s.startswith(f"{name}: not written") for s in out.skipped) != present
    assert not list((tmp_path / "out").glob(".*.tmp"))
