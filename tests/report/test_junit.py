"""junit.xml: valid XML, one test case per gate, a failure element for each failed gate."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from mavtool.report.junit import render_junit


def test_one_testcase_per_gate_with_failures() -> None:
    gates = [
        {"expr": "vio-eval.A.V1.ate.trans.rmse > 0.3", "passed": False, "message": "A <&> 0.4 > 0.3"},
        {"expr": "vio-eval.B.V1.ate.trans.rmse > 0.3", "passed": True, "message": "B = 0.1, not > 0.3"},
    ]
    root = ET.fromstring(render_junit({"gates": gates}).encode())
    suite = root.find("testsuite")
    assert suite is not None and (suite.get("tests"), suite.get("failures")) == ("2", "1")
    cases = suite.findall("testcase")
    assert [c.get("name") for c in cases] == [g["expr"] for g in gates]
    fail = cases[0].find("failure")
    assert fail is not None and fail.get("message") == "A <&> 0.4 > 0.3"
    assert cases[1].find("failure") is None


def test_no_gates_is_an_empty_suite() -> None:
    root = ET.fromstring(render_junit({"gates": []}).encode())
    assert root.get("tests") == "0" and root.find("testsuite") is not None
