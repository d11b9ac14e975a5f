"""``junit.xml`` of a batch report: one test case per gate (docs/methods.md §21).

``<testsuites><testsuite name="mavtool report" tests= failures=><testcase classname="mavtool.report.gates"
name=EXPR>`` with a ``<failure message=...>`` for a failed gate; CI systems (GitHub, GitLab,
Jenkins) show them as tests. A report without gates has an empty suite.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from typing import Any


def render_junit(summary: Mapping[str, Any]) -> str:
    """The JUnit XML text of the summary's gates (UTF-8, with an XML declaration)."""
    gates = list(summary.get("gates", []))
    failures = sum(not g["passed"] for g in gates)
    root = ET.Element("testsuites", {"name": "mavtool report", "tests": str(len(gates)), "failures": str(failures)})
    suite = ET.SubElement(root, "testsuite", {"name": "mavtool report gates", "tests": str(len(gates)),
                                              "failures": str(failures), "errors": "0", "skipped": "0"})
    for g in gates:
        case = ET.SubElement(suite, "testcase", {"classname": "mavtool.report.gates", "name": g["expr"]})
        if not g["passed"]:
            fail = ET.SubElement(case, "failure", {"message": g["message"], "type": "gate"})
            fail.text = g["message"]
        else:
            out = ET.SubElement(case, "system-out")
            out.text = g["message"]
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
