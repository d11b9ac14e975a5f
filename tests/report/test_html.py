"""report.html: one self-contained page, read back with html.parser; the CI workflow that publishes it."""

from __future__ import annotations

import base64
import re
import shlex
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mavtool.report.html import render_html

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
NASTY = "S<b>&x"  # an estimator name that is markup if not escaped
METRICS = ("ate.trans.rmse", "ate.rot_deg.rmse", "rpe.trans.rmse")


def _result(ate: float) -> dict[str, Any]:
    return {"label": "est", "matched": 100,
            "ate": {"trans": {"rmse": ate, "mean": ate * 0.9}, "rot_deg": {"rmse": 10 * ate}},
            "rpe": {"delta": 0.5, "unit": "s", "trans": {"rmse": ate / 3}}}


def small_summary() -> dict[str, Any]:
    """A summary as the report writes it: 2 estimators x 2 datasets x 2-3 trials, one failure, gates."""
    ate = {("okvis", "MH_04"): [0.31, 0.38, 0.33], ("okvis", "V1_02"): [0.11, 0.16, 0.12],
           (NASTY, "MH_04"): [0.41, 0.47], (NASTY, "V1_02"): [0.21, 0.25]}
    tasks: list[dict[str, Any]] = []
    for (est, ds), values in sorted(ate.items()):
        for trial, v in enumerate(values):
            tasks.append({"evaluation": "vio-eval", "estimator": est, "dataset": ds, "trial": trial,
                          "status": "ok", "error": None, "cached": trial == 0, "result": _result(v),
                          "protocol": {"align": "posyaw", "n_align": None, "rpe_delta": 0.5, "rpe_unit": "s",
                                       "matched": 100 + trial},
                          "inputs": {"estimate": f"{trial:064x}", "gt": "ab" * 32}})
    tasks.append({"evaluation": "vio-eval", "estimator": NASTY, "dataset": "V1_02", "trial": 2, "status": "failed",
                  "error": "traj2.txt: line 3 has 7 columns <expected 8> & stops", "cached": False,
                  "result": None, "protocol": {}, "inputs": {}})
    tasks.append({"evaluation": "allan", "estimator": None, "dataset": "imu", "trial": None, "status": "ok",
                  "error": None, "cached": False, "result": {"gyro": {"arw": 0.004}}, "protocol": {}, "inputs": {}})
    aggregates: list[dict[str, Any]] = []
    for (est, ds), values in sorted(ate.items()):
        for metric, scale in zip(METRICS, (1.0, 10.0, 1 / 3), strict=True):
            x = np.array(values) * scale
            aggregates.append({"evaluation": "vio-eval", "estimator": est, "dataset": ds, "metric": metric,
                               "mean": float(x.mean()), "std": float(x.std(ddof=1)), "median": float(np.median(x)),
                               "min": float(x.min()), "max": float(x.max()), "n": len(values)})
    aggregates.append({"evaluation": "allan", "estimator": None, "dataset": "imu", "metric": "gyro.arw",
                       "mean": 0.004, "std": None, "median": 0.004, "min": 0.004, "max": 0.004, "n": 1})
    gates = [{"expr": "vio-eval.okvis.V1_02.ate.trans.rmse > 0.3", "metric": "ate.trans.rmse", "value": 0.12,
              "threshold": 0.3, "op": ">", "passed": True, "message": ""},
             {"expr": f"vio-eval.{NASTY}.MH_04.ate.trans.rmse > 0.4", "metric": "ate.trans.rmse", "value": 0.44,
              "threshold": 0.4, "op": ">", "passed": False,
              "message": f"vio-eval.{NASTY}.MH_04.ate.trans.rmse = 0.44 > 0.4"}]
    return {"protocol": {"mavtool_version": "0.0-test", "evaluations": {"vio-eval": {"align": "posyaw"}}},
            "tasks": tasks, "aggregates": aggregates, "gates": gates}


def tiny_png(rgb: tuple[int, int, int] = (200, 30, 30), size: int = 8) -> bytes:
    """A valid PNG written by matplotlib (independent of report.plots)."""
    import io

    import matplotlib.image as mpimg

    buf = io.BytesIO()
    mpimg.imsave(buf, np.tile(np.array(rgb, np.uint8), (size, size, 1)), format="png")
    return buf.getvalue()


class Page(HTMLParser):
    """The parts of a page the tests read: tags, attributes, text, tables (cell texts per row)."""

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.tags: list[str] = []
        self.attrs: list[tuple[str, str, str]] = []  # (tag, name, value)
        self.text: list[str] = []
        self.tables: list[dict[str, Any]] = []
        self._cell: list[str] | None = None
        self._caption: list[str] | None = None
        self.feed(text)
        self.close()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append(tag)
        self.attrs += [(tag, k, v or "") for k, v in attrs]
        if tag == "table":
            self.tables.append({"caption": "", "rows": []})
        elif tag == "tr":
            self.tables[-1]["rows"].append([])
        elif tag in ("td", "th"):
            self._cell = []
        elif tag == "caption":
            self._caption = []

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1]["rows"][-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "caption" and self._caption is not None:
            self.tables[-1]["caption"] = "".join(self._caption)
            self._caption = None

    def handle_data(self, data: str) -> None:
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)
        if self._caption is not None:
            self._caption.append(data)

    def table(self, caption_part: str) -> list[list[str]]:
        return next(t["rows"] for t in self.tables if caption_part in t["caption"])


def test_images_are_inline_pngs_and_nothing_is_fetched():
    plots = {"vio-eval_V1_02.png": tiny_png(), "vio-eval_MH_04.png": tiny_png((10, 10, 200))}
    page = Page(render_html(small_summary(), plots))
    srcs = [v for tag, k, v in page.attrs if tag == "img" and k == "src"]
    assert len(srcs) == 2
    decoded = []
    for src in srcs:
        assert src.startswith("data:image/png;base64,")
        decoded.append(base64.b64decode(src.split(",", 1)[1], validate=True))
        assert decoded[-1][:8] == PNG_SIGNATURE
    assert sorted(decoded) == sorted(plots.values())
    links = [v for _, k, v in page.attrs if k in ("src", "href", "action", "data", "poster", "srcset")]
    assert links and not [v for v in links if re.match(r"\s*(https?:)?//", v, re.I)]
    assert all(v.startswith(("#", "data:")) for v in links), links
    # no script, no stylesheet link, no frame: the page needs nothing but itself
    assert not {"script", "link", "iframe", "object", "embed"} & set(page.tags)
    css = "".join(t for t in page.text if "{" in t)
    assert "url(" not in css and "@import" not in css


def test_text_is_escaped():
    s = small_summary()
    s["protocol"]["evaluations"]["vio-eval"]["note"] = "</td></table><script>alert(1)</script>"
    text = render_html(s, {})
    page = Page(text)
    assert "b" not in page.tags and "script" not in page.tags  # NASTY's <b> and the note stay text
    joined = "".join(page.text)
    assert NASTY in joined and "</td></table><script>alert(1)</script>" in joined
    assert "traj2.txt: line 3 has 7 columns <expected 8> & stops" in joined
    assert "S&lt;b&gt;&amp;x" in text


def test_aggregate_tables_show_mean_std_n_per_estimator_and_dataset():
    s = small_summary()
    page = Page(render_html(s, {}))
    rows = page.table("(ate.trans.rmse)")
    assert rows[0] == ["estimator", "MH_04", "V1_02"]
    ate = {"okvis": {"MH_04": [0.31, 0.38, 0.33], "V1_02": [0.11, 0.16, 0.12]},
           NASTY: {"MH_04": [0.41, 0.47], "V1_02": [0.21, 0.25]}}
    body = {r[0]: r[1:] for r in rows[1:]}
    assert set(body) == set(ate)
    for est, per_ds in ate.items():
        want = [f"{np.mean(v):.4g} ± {np.std(v, ddof=1):.4g} ({len(v)})" for v in per_ds.values()]
        assert body[est] == want
    rot = {r[0]: r[1:] for r in page.table("(ate.rot_deg.rmse)")[1:]}
    assert rot["okvis"][0] == f"{np.mean([3.1, 3.8, 3.3]):.4g} ± {np.std([3.1, 3.8, 3.3], ddof=1):.4g} (3)"
    # an evaluation without listed headline metrics shows all of its metrics; no std with one trial
    assert page.table("gyro.arw")[1] == ["-", "0.004 (1)"]


def test_gates_trials_and_failures():
    s = small_summary()
    page = Page(render_html(s, {}))
    joined = "".join(page.text)
    assert "FAIL: 1 of 2 gates failed" in joined
    gates = next(t["rows"] for t in page.tables if t["rows"][0][:2] == ["result", "gate"])
    assert [(r[0], r[1]) for r in gates[1:]] == [(("pass" if g["passed"] else "FAIL"), g["expr"]) for g in s["gates"]]
    trials = next(t["rows"] for t in page.tables
                  if t["rows"][0][:3] == ["estimator", "dataset", "trial"] and "ate.trans.rmse" in t["rows"][0])
    vio = [t for t in s["tasks"] if t["evaluation"] == "vio-eval"]
    assert len(trials) - 1 == len(vio)
    col = trials[0].index("ate.trans.rmse")
    assert [r[col] for r in trials[1:]] == [
        "-" if t["result"] is None else f"{t['result']['ate']['trans']['rmse']:.4g}" for t in vio]
    # the per-trial protocol entry that varies ("matched") is shown per trial, the common ones once
    pcol = trials[0].index("protocol")
    assert trials[1][pcol] == "matched=100"
    failed = next(t["rows"] for t in page.tables if t["rows"][0][-1] == "error")
    assert failed[1:] == [["vio-eval", NASTY, "V1_02", "2", "traj2.txt: line 3 has 7 columns <expected 8> & stops"]]
    s["gates"] = [g for g in s["gates"] if g["passed"]]
    assert "PASS: all 1 gates passed" in "".join(Page(render_html(s, {})).text)


def test_same_summary_same_page():
    plots = {"a.png": tiny_png()}
    assert render_html(small_summary(), plots) == render_html(small_summary(), plots)


def test_protocol_once_per_evaluation_and_what_varies_per_trial():
    page = Page(render_html(small_summary(), {}))
    vio = next(t["rows"] for t in page.tables if ["align", "posyaw"] in t["rows"])
    # the evaluation's parameter once (not again from the tasks), the tasks' common entries, then what varies
    assert vio[1:] == [["align", "posyaw"], ["n_align", "null"], ["rpe_delta", "0.5"], ["rpe_unit", "s"],
                       ["matched", "varies: see the trial table"]]
    assert ["mavtool_version", "0.0-test"] in page.tables[0]["rows"]


# --- the CI workflow example that publishes the page (docs/report-ci.md) ---

REPO = Path(__file__).resolve().parents[2]
WORKFLOW = REPO / "docs" / "examples" / "report-workflow.yml"
CI_DOC = REPO / "docs" / "report-ci.md"


def _commands(script: str, program: str) -> list[list[str]]:
    """The argument lists of every ``program ...`` line of a shell text (continuations joined)."""
    joined = re.sub(r"\\\n\s*", " ", script)
    out = []
    for line in joined.splitlines():
        line = re.sub(r"^\s*(\w+=\S+\s+)*", "", line)  # leading VAR=value assignments
        if line.startswith(program + " "):
            out.append(shlex.split(line, comments=True)[len(program.split()):])
    return out


def _options(args: list[str]) -> set[str]:
    return {a.split("=", 1)[0] for a in args if a.startswith("--")}


def test_workflow_example_runs_the_report_and_publishes_it_whatever_the_gates():
    doc = yaml.safe_load(WORKFLOW.read_text(encoding="utf-8"))
    assert {"push", "pull_request"} <= set(doc.get("on", doc.get(True)))  # YAML 1.1 reads `on` as True
    steps = doc["jobs"]["report"]["steps"]
    run = [i for i, s in enumerate(steps) if _commands(s.get("run", ""), "mavtool report")]
    assert len(run) == 1
    report_step = steps[run[0]]
    assert "if" not in report_step and not report_step.get("continue-on-error")  # its exit 1 fails the job
    (args,) = _commands(report_step["run"], "mavtool report")
    assert args[0] == "$PWD/report.yaml" and args[args.index("--out") + 1] == "report" and "--fail-if" in args
    after = steps[run[0] + 1:]
    assert all(s.get("if") == "always()" for s in after)
    summary = next(s for s in after if "GITHUB_STEP_SUMMARY" in s.get("run", ""))
    assert re.search(r'cat report/report\.md >> "\$GITHUB_STEP_SUMMARY"', summary["run"])
    upload = next(s for s in after if s.get("uses", "").startswith("actions/upload-artifact@"))
    assert upload["with"]["path"].rstrip("/") == "report"
    junit = next(s for s in after if "report_paths" in s.get("with", {}))
    assert junit["with"]["report_paths"] == "report/junit.xml"
    assert doc["permissions"]["checks"] == "write"


def test_ci_docs_name_only_options_that_exist():
    from distributed.cli.dask_scheduler import main as dask_scheduler
    from distributed.cli.dask_worker import main as dask_worker

    from mavtool.commands.report import report

    known = {
        "mavtool report": {o for p in report.params for o in p.opts},
        "dask scheduler": {o for p in dask_scheduler.params for o in p.opts} | {"--help"},
        "dask worker": {o for p in dask_worker.params for o in p.opts} | {"--help"},
    }
    workflow = "\n".join(s.get("run", "") for s in yaml.safe_load(WORKFLOW.read_text())["jobs"]["report"]["steps"])
    blocks = "\n".join(re.findall(r"```sh\n(.*?)```", CI_DOC.read_text(encoding="utf-8"), re.S))
    inline = "\n".join(re.findall(r"`(mavtool report [^`]*)`", CI_DOC.read_text(encoding="utf-8")))
    seen = {k: 0 for k in known}
    for text in (workflow, blocks, inline):
        for program, options in known.items():
            for args in _commands(text, program):
                seen[program] += 1
                assert _options(args) <= options, (program, _options(args) - options)
    assert seen["mavtool report"] >= 3 and seen["dask scheduler"] >= 1 and seen["dask worker"] >= 1
    # every option the page writes in backquotes is an option of mavtool report or of dask
    named = set(re.findall(r"`(--[a-z][a-z-]*)", CI_DOC.read_text(encoding="utf-8")))
    assert named and named <= set().union(*known.values()), named - set().union(*known.values())
