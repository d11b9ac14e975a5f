"""``report.html``: the batch report as one self-contained page (docs/methods.md §21).

One file, readable offline and without scripts: inline CSS, the plots as ``data:image/png``
URIs, links only to fragments of the page itself. Sections: the verdict of the gates, the
protocol (what a reader needs to reproduce each number), the gates, the aggregate tables per
evaluation (estimator x dataset, ``mean ± std (n)``), the plots, every trial, and the failed
tasks with their one-line errors. All text from the summary is HTML-escaped. A pure function
of its arguments: the same summary and plots give the same bytes.
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from mavtool.report.plots import KEY_METRICS, metric_value

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif;color:#1b1b1b;
 background:#fff;margin:0 auto;max-width:1150px;padding:0 16px 40px;line-height:1.4;font-size:14px}
h1{font-size:24px;margin:18px 0 6px}h2{font-size:19px;margin:26px 0 8px;border-bottom:2px solid #333}
h3{font-size:16px;margin:18px 0 6px}nav a{margin-right:12px}
table{border-collapse:collapse;margin:6px 0 14px;font-size:13px}
th,td{border-bottom:1px solid #555;padding:3px 9px;text-align:left;vertical-align:top}
th{background:#e8e8e8;border-bottom:2px solid #222}td.num{text-align:right;font-variant-numeric:tabular-nums}
caption{text-align:left;font-weight:600;padding:2px 0}
.pass{color:#11631f;font-weight:600}.fail{color:#a3161b;font-weight:600}
.verdict{padding:8px 12px;border:2px solid;display:inline-block;margin:4px 0}
code{font-size:12px}figure{margin:8px 0 18px}figure img{max-width:100%;height:auto;border:1px solid #ccc}
figcaption{font-size:12px;color:#444}details{margin:6px 0 14px}.muted{color:#666}
"""


def _e(value: Any) -> str:
    """Text (or any value's ``str``) escaped for HTML content and attributes."""
    return html.escape(str(value), quote=True)


def _num(value: Any) -> str:
    """A number for a table cell: 4 significant digits, the exact value as tooltip."""
    if value is None:
        return '<td class="num muted">-</td>'
    if isinstance(value, bool):
        return f"<td>{_e(value)}</td>"
    if isinstance(value, int):
        return f'<td class="num">{value}</td>'
    if isinstance(value, float):
        if not math.isfinite(value):
            return f'<td class="num">{_e(value)}</td>'
        return f'<td class="num" title="{value!r}">{value:.4g}</td>'
    return f"<td>{_e(value)}</td>"


def _table(head: Sequence[str], rows: Iterable[Sequence[str]], caption: str | None = None,
           cls: str = "") -> str:
    """A table; ``rows`` are lists of ready ``<td>`` cells, ``head`` plain text."""
    cap = f"<caption>{_e(caption)}</caption>" if caption else ""
    th = "".join(f"<th>{_e(h)}</th>" for h in head)
    body = "\n".join("<tr>" + "".join(r) + "</tr>" for r in rows)
    c = f' class="{_e(cls)}"' if cls else ""
    return f"<table{c}>{cap}<thead><tr>{th}</tr></thead><tbody>\n{body}\n</tbody></table>"


def _td(value: Any, cls: str = "") -> str:
    c = f' class="{cls}"' if cls else ""
    return f"<td{c}>{_e('-' if value is None else value)}</td>"


def _flat(node: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """Dotted leaves of a JSON document (lists kept whole)."""
    if isinstance(node, Mapping):
        out: list[tuple[str, Any]] = []
        for k in sorted(node, key=str):
            out += _flat(node[k], f"{prefix}.{k}" if prefix else str(k))
        return out
    return [(prefix, node)]


def _value_text(value: Any) -> str:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return value
    return json.dumps(value, sort_keys=True)


def _evaluations(summary: Mapping[str, Any]) -> list[str]:
    names = {str(t.get("evaluation")) for t in summary.get("tasks", [])}
    names |= {str(a.get("evaluation")) for a in summary.get("aggregates", [])}
    return sorted(names)


def _metrics_shown(evaluation: str, aggregates: Sequence[Mapping[str, Any]]) -> list[tuple[str, str]]:
    """The headline metrics of an evaluation (all of its metrics when it has none listed)."""
    present = {str(a.get("metric")) for a in aggregates if a.get("evaluation") == evaluation}
    if evaluation in KEY_METRICS:
        return [(m, label) for m, label in KEY_METRICS[evaluation] if m in present]
    return [(m, m) for m in sorted(present)]


def _mean_std(a: Mapping[str, Any]) -> str:
    mean, std, n = a.get("mean"), a.get("std"), a.get("n")
    if not isinstance(mean, int | float) or isinstance(mean, bool):
        return '<td class="num muted">-</td>'
    spread = f" ± {std:.4g}" if isinstance(std, int | float) and math.isfinite(std) else ""
    return f'<td class="num" title="mean {mean!r}, std {std!r}, n {n!r}">{mean:.4g}{spread} ({_e(n)})</td>'


def _verdict(gates: Sequence[Mapping[str, Any]]) -> str:
    if not gates:
        return '<p class="verdict muted">no gates</p>'
    failed = [g for g in gates if not g.get("passed")]
    if failed:
        return f'<p class="verdict fail">FAIL: {len(failed)} of {len(gates)} gates failed</p>'
    return f'<p class="verdict pass">PASS: all {len(gates)} gates passed</p>'


def _section_counts(tasks: Sequence[Mapping[str, Any]]) -> str:
    ok = sum(1 for t in tasks if t.get("status") == "ok")
    cached = sum(1 for t in tasks if t.get("cached"))
    return (f"<p>{len(tasks)} tasks: {ok} ok, {len(tasks) - ok} failed; "
            f"{cached} taken from the cache.</p>")


def _protocol_split(flats: Sequence[Mapping[str, Any]]) -> tuple[dict[str, Any], list[str]]:
    """Protocol entries with one value in every task that records them, and the keys that vary."""
    common: dict[str, Any] = {}
    varying: list[str] = []
    for k in sorted(set().union(*flats)) if flats else []:
        present = [f[k] for f in flats if k in f]
        if len({json.dumps(v, sort_keys=True) for v in present}) == 1:
            common[k] = present[0]
        else:
            varying.append(k)
    return common, varying


def _protocol_section(summary: Mapping[str, Any], tasks: Sequence[Mapping[str, Any]]) -> str:
    proto = summary.get("protocol", {}) or {}
    parts = ['<section id="protocol"><h2>Protocol</h2>']
    top = [(k, v) for k, v in _flat({k: v for k, v in proto.items() if k != "evaluations"})]
    if top:
        parts.append(_table(["key", "value"], ([_td(k), f"<td><code>{_e(_value_text(v))}</code></td>"]
                                               for k, v in top)))
    evals = proto.get("evaluations", {}) or {}
    for name in sorted(set(evals) | set(_evaluations(summary))):
        parts.append(f"<h3>{_e(name)}</h3>")
        # the evaluation's parameters, then what its tasks record beyond them: entries with one
        # value in every task once, entries that vary per task in the trial table
        params = dict(_flat(evals.get(name, {})))
        common, varying = _protocol_split([dict(_flat(t.get("protocol") or {})) for t in tasks
                                           if t.get("evaluation") == name])
        rows = sorted(params.items())
        rows += sorted((k if k not in params else f"{k} (tasks)", v) for k, v in common.items()
                       if k not in params or json.dumps(v, sort_keys=True) != json.dumps(params[k], sort_keys=True))
        rows += [(k, "varies: see the trial table") for k in varying]
        if rows:
            parts.append(_table(["key", "value"], ([_td(k), f"<td><code>{_e(_value_text(v))}</code></td>"]
                                                   for k, v in rows)))
        else:
            parts.append('<p class="muted">no protocol recorded</p>')
    parts.append("</section>")
    return "\n".join(parts)


def _gates_section(gates: Sequence[Mapping[str, Any]]) -> str:
    parts = ['<section id="gates"><h2>Gates</h2>', _verdict(gates)]
    if gates:
        rows = []
        for g in gates:
            ok = bool(g.get("passed"))
            rows.append([f'<td class="{"pass" if ok else "fail"}">{"pass" if ok else "FAIL"}</td>',
                         f"<td><code>{_e(g.get('expr', ''))}</code></td>", _num(g.get("value")),
                         _td(g.get("op")), _num(g.get("threshold")), _td(g.get("message") or "")])
        parts.append(_table(["result", "gate", "value", "op", "threshold", "message"], rows))
    parts.append("</section>")
    return "\n".join(parts)


def _plots_section(plots: Mapping[str, bytes]) -> str:
    if not plots:
        return ""
    parts = ['<section id="plots"><h2>Plots</h2>']
    for name in sorted(plots):
        data = base64.b64encode(plots[name]).decode("ascii")
        parts.append(f'<figure><img src="data:image/png;base64,{data}" alt="{_e(name)}">'
                     f"<figcaption>{_e(name)}</figcaption></figure>")
    parts.append("</section>")
    return "\n".join(parts)


def _aggregates_section(summary: Mapping[str, Any]) -> str:
    aggs: list[Mapping[str, Any]] = list(summary.get("aggregates", []))
    parts = ['<section id="aggregates"><h2>Aggregates over trials</h2>',
             '<p class="muted">mean ± std (n ok trials) per estimator and dataset; std as in summary.json '
             '(sample, ddof 1).</p>']
    for ev in _evaluations(summary):
        mine = [a for a in aggs if a.get("evaluation") == ev]
        if not mine:
            continue
        parts.append(f'<h3 id="agg-{_e(ev)}">{_e(ev)}</h3>')
        estimators = sorted({"-" if a.get("estimator") is None else str(a.get("estimator")) for a in mine})
        datasets = sorted({str(a.get("dataset")) for a in mine})
        index = {("-" if a.get("estimator") is None else str(a.get("estimator")), str(a.get("dataset")),
                  str(a.get("metric"))): a for a in mine}
        for metric, label in _metrics_shown(ev, mine):
            rows = [[_td(est), *(_mean_std(index[(est, ds, metric)]) if (est, ds, metric) in index
                                 else '<td class="muted">-</td>' for ds in datasets)]
                    for est in estimators]
            parts.append(_table(["estimator", *datasets], rows, caption=label if label == metric else f"{label} ({metric})",
                                cls="agg"))
        full = [[_td(a.get("estimator")), _td(a.get("dataset")), f"<td><code>{_e(a.get('metric'))}</code></td>",
                 _num(a.get("mean")), _num(a.get("std")), _num(a.get("median")), _num(a.get("min")),
                 _num(a.get("max")), _num(a.get("n"))] for a in mine]
        parts.append(f"<details><summary>all {len(mine)} aggregates of {_e(ev)}</summary>"
                     + _table(["estimator", "dataset", "metric", "mean", "std", "median", "min", "max", "n"], full)
                     + "</details>")
    parts.append("</section>")
    return "\n".join(parts)


def _short_inputs(inputs: Any) -> str:
    if not isinstance(inputs, Mapping) or not inputs:
        return '<td class="muted">-</td>'
    cells = ", ".join(f'{_e(role)} <code title="{_e(h)}">{_e(str(h)[:12])}</code>' for role, h in sorted(inputs.items()))
    return f"<td>{cells}</td>"


def _trials_section(summary: Mapping[str, Any], tasks: Sequence[Mapping[str, Any]]) -> str:
    parts = ['<section id="trials"><h2>Trials</h2>', _section_counts(tasks)]
    for ev in _evaluations(summary):
        mine = [t for t in tasks if t.get("evaluation") == ev]
        if not mine:
            continue
        aggs = [a for a in summary.get("aggregates", []) if a.get("evaluation") == ev]
        metrics = [m for m, _ in _metrics_shown(ev, aggs)][:6]
        flats = [dict(_flat(t.get("protocol") or {})) for t in mine]
        varying = _protocol_split(flats)[1]
        rows = []
        for t, f in zip(mine, flats, strict=True):
            ok = t.get("status") == "ok"
            row = [_td(t.get("estimator")), _td(t.get("dataset")), _num(t.get("trial")),
                   f'<td class="{"pass" if ok else "fail"}">{_e(t.get("status"))}</td>',
                   _td("yes" if t.get("cached") else "no")]
            row += [_num(metric_value(t.get("result"), m)) for m in metrics]
            if varying:
                row.append(_td("; ".join(f"{k}={_value_text(f.get(k))}" for k in varying)))
            row.append(_short_inputs(t.get("inputs")))
            rows.append(row)
        head = ["estimator", "dataset", "trial", "status", "cached", *metrics,
                *(["protocol"] if varying else []), "inputs (sha256)"]
        parts.append(f"<h3>{_e(ev)}</h3>" + _table(head, rows, cls="trials"))
    parts.append("</section>")
    return "\n".join(parts)


def _failed_section(tasks: Sequence[Mapping[str, Any]]) -> str:
    failed = [t for t in tasks if t.get("status") != "ok"]
    parts = ['<section id="failed"><h2>Failed tasks</h2>']
    if not failed:
        parts.append('<p class="pass">none</p>')
    else:
        rows = [[_td(t.get("evaluation")), _td(t.get("estimator")), _td(t.get("dataset")), _num(t.get("trial")),
                 f'<td class="fail">{_e(t.get("error") or "(no message)")}</td>'] for t in failed]
        parts.append(_table(["evaluation", "estimator", "dataset", "trial", "error"], rows, cls="failed"))
    parts.append("</section>")
    return "\n".join(parts)


def render_html(summary: Mapping[str, Any], plots: Mapping[str, bytes]) -> str:
    """The whole page as text (UTF-8), self-contained: no script, no external resource."""
    tasks: list[Mapping[str, Any]] = list(summary.get("tasks", []))
    gates: list[Mapping[str, Any]] = list(summary.get("gates", []))
    version = (summary.get("protocol") or {}).get("mavtool_version", "")
    nav = " ".join(f'<a href="#{s}">{s}</a>' for s in
                   ("protocol", "gates", "aggregates", *(["plots"] if plots else []), "trials", "failed"))
    body = [
        f"<header><h1>mavtool report</h1><p class=\"muted\">mavtool {_e(version)}</p>{_verdict(gates)}"
        f"{_section_counts(tasks)}"
        f"<nav>{nav}</nav></header>",
        _protocol_section(summary, tasks),
        _gates_section(gates),
        _aggregates_section(summary),
        _plots_section(plots),
        _trials_section(summary, tasks),
        _failed_section(tasks),
    ]
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>mavtool report</title><style>{_CSS}</style></head>\n<body>\n"
            + "\n".join(p for p in body if p) + "\n</body></html>\n")
