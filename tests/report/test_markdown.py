"""report.md is valid CommonMark with pipe tables, escaped names and no raw HTML (docs/methods.md §21)."""

from __future__ import annotations

from typing import Any

import pytest
from markdown_it import MarkdownIt
from markdown_it.token import Token

from mavtool.report.markdown import md_escape, render_markdown
from tests.report.test_tables import make_summary

NAME = "S_MSCKF & co|*x*"


def summary() -> dict[str, Any]:
    s = make_summary()
    for t in s["tasks"]:
        t["inputs"] = {"gt": "ab" * 32, "estimate": "0123456789abcdef" * 4}
        if t["evaluation"] == "vio-eval" and t["status"] == "ok":
            t["protocol"] = {"align": "posyaw", "n_align": "all", "aligned_frames": 180 + (t["trial"] or 0),
                             "rpe_delta": 0.5, "rpe_unit": "s", "max_diff_s": 0.01}
    s["gates"] = [
        {"expr": f"vio-eval.{NAME}.V1_02.ate.trans.rmse > 0.3", "metric": "ate.trans.rmse", "value": 0.0689,
         "threshold": 0.3, "op": ">", "passed": True, "message": "0.0689 is not > 0.3"},
        {"expr": "vio-eval.vins.MH_04.ate.trans.rmse > 0.1", "metric": "ate.trans.rmse", "value": 0.2,
         "threshold": 0.1, "op": ">", "passed": False, "message": "0.2 > 0.1"},
    ]
    return s


def parsers() -> list[MarkdownIt]:
    return [MarkdownIt("commonmark").enable("table"), MarkdownIt("gfm-like", {"linkify": False})]


def tables_of(tokens: list[Token]) -> list[list[list[str]]]:
    """Each table as rows of cell texts (header row first)."""
    out: list[list[list[str]]] = []
    row: list[str] | None = None
    for i, tok in enumerate(tokens):
        if tok.type == "table_open":
            out.append([])
        elif tok.type == "tr_open":
            row = []
        elif tok.type in ("th_open", "td_open") and row is not None:
            row.append(tokens[i + 1].content if tokens[i + 1].type == "inline" else "")
        elif tok.type == "tr_close" and row is not None:
            out[-1].append(row)
            row = None
    return out


def inline_text(tok: Token) -> str:
    """The rendered text of an inline token (escapes resolved)."""
    return "".join(c.content for c in tok.children or [] if c.type in ("text", "code_inline"))


@pytest.mark.parametrize("md", parsers(), ids=["commonmark+table", "gfm-like"])
def test_tokens_tables_headings_no_html(md: MarkdownIt) -> None:
    text = render_markdown(summary())
    tokens = md.parse(text)
    assert not [t for t in tokens if t.type in ("html_block", "html_inline")]
    assert not [c for t in tokens for c in t.children or [] if c.type == "html_inline"]
    headings = [(t.tag, tokens[i + 1].content) for i, t in enumerate(tokens) if t.type == "heading_open"]
    assert headings[0] == ("h1", "mavtool report")
    assert [h for h in headings if h[0] == "h2"] == [("h2", s) for s in ("Protocol", "Gates", "Results", "Failed tasks", "Inputs")]
    assert [c for tag, c in headings if tag == "h3"] == [
        "Table 4-1: scale error (Eq. 4-4)", "Table 4-2: RPE (Eq. 4-5) and ATE (Eq. 4-6)",
        "Table 5-1: obstacle estimation errors", "Table A-3: identified parameters of the dynamic model",
        "allan: every metric over the trials"]  # generic tables only for evaluations without a thesis table
    tables = tables_of(tokens)
    # header + rows, cells per row: 4-1: 2 estimator x dataset, 2 metrics; 4-2: 4 metrics; 5-1: 2 obstacles;
    # 1 dataset, 8 parameters; allan: dataset, metric, 6 stats (no estimator); inputs: one row per task
    shapes = [(len(t), {len(r) for r in t}) for t in tables]
    assert shapes == [(3, {5}), (3, {7}), (3, {5}), (2, {10}), (2, {8}), (1 + len(summary()["tasks"]), {2})]
    assert tables[1][1][2] == "0.08440 ± 0.00062"


def test_names_are_escaped_and_render_as_written() -> None:
    md = MarkdownIt("commonmark").enable("table")
    tokens = md.parse(render_markdown(summary()))
    named = [tokens[i + 1] for i, t in enumerate(tokens) if t.type == "td_open" and inline_text(tokens[i + 1]) == NAME]
    assert len(named) == 2  # Tables 4-1 and 4-2: the | did not split the cell
    assert all(c.type == "text" for t in named for c in t.children or [])  # the * did not emphasise
    gate_items = [inline_text(t) for t in tokens if t.type == "inline" and "ate.trans.rmse >" in inline_text(t)]
    assert gate_items == [f"PASS: vio-eval.{NAME}.V1_02.ate.trans.rmse > 0.3: 0.0689 is not > 0.3",
                          "FAIL: vio-eval.vins.MH_04.ate.trans.rmse > 0.1: 0.2 > 0.1"]
    assert md_escape("a|b*c_d<e>") == "a\\|b\\*c\\_d\\<e\\>"


def test_protocol_failed_tasks_and_hashes() -> None:
    text = render_markdown(summary())
    assert "- mavtool version: 0.1.0" in text
    proto = next(ln for ln in text.splitlines() if ln.startswith("- vio-eval: "))
    assert proto == ("- vio-eval: alignment posyaw; over N = all frames; aligned frames 180 to 182; RPE delta 0.5;"
                     " RPE unit s; association max\\_diff 0.01 s")
    assert "- vio-eval / vins / MH\\_05 / single run: laptop/vins/laptop\\_vins\\_MH\\_05: rpg run folder" in text
    assert "gt `abababababab`" in text and "ab" * 7 not in text
    assert "Gates **FAILED** (1 of 2 passed)" in text


def test_an_empty_summary_renders() -> None:
    text = render_markdown({"protocol": {"mavtool_version": "0.1.0"}, "tasks": [], "aggregates": [], "gates": []})
    tokens = MarkdownIt("commonmark").enable("table").parse(text)
    assert "No results." in text and "- no gates" in text
    assert len(tables_of(tokens)) == 1  # the (empty) inputs table
