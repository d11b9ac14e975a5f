"""The plots of a batch report: per-trial spread per estimator (docs/methods.md §21).

For every dataset of the ``vio-eval`` (and ``vio``) evaluation one figure: a box plot per metric group
(ATE translation RMSE [m], ATE rotation RMSE [deg], RPE translation RMSE [m]) with one box per
estimator over its ok trials and each trial drawn as a dot (the multi-trial comparison of
rpg_trajectory_evaluation). The figures are drawn on a private Agg canvas (no pyplot state,
no user ``matplotlibrc``) with a fixed size, dpi and style, and saved without the software
tag, so the same summary gives the same PNG bytes.
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib
import matplotlib.style as mstyle
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

# (metric path in a task's result, axis label); the first is the headline metric of the evaluation
_TRAJECTORY_METRICS = (
    ("ate.trans.rmse", "ATE trans RMSE [m]"),
    ("ate.rot_deg.rmse", "ATE rot RMSE [deg]"),
    ("rpe.trans.rmse", "RPE trans RMSE [m]"),
)
#: "vio" (mavtool vio, then evaluated as vio-eval does) has the same result layout
KEY_METRICS: dict[str, tuple[tuple[str, str], ...]] = {"vio-eval": _TRAJECTORY_METRICS, "vio": _TRAJECTORY_METRICS}

DPI = 100
PANEL_SIZE_IN = (4.2, 3.6)  # width, height of one metric panel [inch]
_BOX_COLOR = "#4c72b0"
_DOT_COLOR = "#222222"


def metric_value(result: Mapping[str, Any] | None, path: str) -> float | None:
    """The finite number at dotted ``path`` of a task's result, or None."""
    node: Any = result
    for key in path.split("."):
        if not isinstance(node, Mapping) or key not in node:
            return None
        node = node[key]
    if isinstance(node, bool) or not isinstance(node, int | float):
        return None
    value = float(node)
    return value if math.isfinite(value) else None


def plot_name(evaluation: str, dataset: str) -> str:
    """File-safe name of a figure, e.g. ``vio-eval_V1_02.png``."""
    safe = re.sub(r"[^A-Za-z0-9._-]+", "-", f"{evaluation}_{dataset}").strip("-.") or "plot"
    return f"{safe}.png"


def _label(name: Any) -> str:
    return "-" if name is None else str(name)


def trial_values(tasks: Sequence[Mapping[str, Any]], evaluation: str, dataset: str,
                 metric: str) -> dict[str, list[float]]:
    """Per estimator label, the metric over the ok trials of one (evaluation, dataset), in task order."""
    out: dict[str, list[float]] = {}
    for t in tasks:
        if t.get("evaluation") != evaluation or str(t.get("dataset")) != dataset or t.get("status") != "ok":
            continue
        v = metric_value(t.get("result"), metric)
        if v is not None:
            out.setdefault(_label(t.get("estimator")), []).append(v)
    return out


def _rpe_label(tasks: Sequence[Mapping[str, Any]], label: str) -> str:
    """The RPE axis label with its delta and unit when all trials share them."""
    deltas = {(r.get("rpe", {}).get("delta"), r.get("rpe", {}).get("unit"))
              for t in tasks if isinstance(r := t.get("result"), Mapping) and isinstance(r.get("rpe"), Mapping)}
    if len(deltas) == 1:
        delta, unit = next(iter(deltas))
        if isinstance(delta, int | float) and isinstance(unit, str):
            return f"{label}, delta {delta:g} {unit}"
    return label


def _figure(dataset: str, evaluation: str, panels: list[tuple[str, dict[str, list[float]]]]) -> bytes:
    # fixed over the defaults, so the bytes do not depend on a user's matplotlibrc; names are text,
    # never mathtext ("$" stays "$")
    with mstyle.context("default"), matplotlib.rc_context({
        "font.size": 9.0, "axes.grid": True, "grid.alpha": 0.35, "text.usetex": False, "text.parse_math": False,
    }):
        fig = Figure(figsize=(PANEL_SIZE_IN[0] * len(panels), PANEL_SIZE_IN[1]), dpi=DPI)
        FigureCanvasAgg(fig)
        axes = fig.subplots(1, len(panels), squeeze=False)[0]
        for ax, (ylabel, groups) in zip(axes, panels, strict=True):
            names = sorted(groups)
            data = [groups[n] for n in names]
            positions = list(range(1, len(names) + 1))
            ax.boxplot(data, positions=positions, widths=0.5, showfliers=False, patch_artist=True,
                       boxprops={"facecolor": _BOX_COLOR, "alpha": 0.35, "edgecolor": _BOX_COLOR},
                       medianprops={"color": _BOX_COLOR, "linewidth": 1.6})
            for pos, values in zip(positions, data, strict=True):
                # trials side by side at fixed offsets (no random jitter: the bytes must repeat)
                k = len(values)
                offsets = [0.0] if k == 1 else [-0.15 + 0.3 * i / (k - 1) for i in range(k)]
                ax.plot([pos + o for o in offsets], values, "o", color=_DOT_COLOR, markersize=3.0, alpha=0.8)
            ax.set_xticks(positions)
            ax.set_xticklabels(names, rotation=20 if len(names) > 2 else 0, ha="right" if len(names) > 2 else "center")
            ax.set_ylabel(ylabel)
            ax.set_xlim(0.4, len(names) + 0.6)
            n = sorted({len(v) for v in data})
            ntxt = f"{n[0]}" if len(n) == 1 else f"{n[0]}-{n[-1]}"
            ax.set_title(f"{ylabel.split(' [')[0]} (n = {ntxt} trials)", fontsize=9)
        fig.suptitle(f"{evaluation} · {dataset}", fontsize=10)
        # fixed margins [inch] (tight_layout measures every text: slower, and no better here)
        w, h = fig.get_size_inches()
        fig.subplots_adjust(left=0.75 / w, right=1 - 0.15 / w, bottom=0.75 / h, top=1 - 0.6 / h, wspace=0.38)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()


def report_plots(summary: Mapping[str, Any]) -> dict[str, bytes]:
    """Figure name (``<evaluation>_<dataset>.png``) -> PNG bytes, sorted by name.

    One figure per dataset of each evaluation in ``KEY_METRICS`` that has an ok trial with
    one of its metrics; a panel per metric that has a value. Deterministic in ``summary``.
    """
    tasks: list[Mapping[str, Any]] = list(summary.get("tasks", []))
    out: dict[str, bytes] = {}
    for evaluation, metrics in KEY_METRICS.items():
        datasets = sorted({str(t.get("dataset")) for t in tasks if t.get("evaluation") == evaluation})
        for dataset in datasets:
            panels = []
            for metric, label in metrics:
                groups = trial_values(tasks, evaluation, dataset, metric)
                if groups:
                    if metric.startswith("rpe."):
                        ds_tasks = [t for t in tasks if t.get("evaluation") == evaluation
                                    and str(t.get("dataset")) == dataset and t.get("status") == "ok"]
                        label = _rpe_label(ds_tasks, label)
                    panels.append((label, groups))
            if not panels:
                continue
            name = plot_name(evaluation, dataset)
            base, i = name[:-4], 2
            while name in out:  # two datasets whose names sanitise alike
                name, i = f"{base}-{i}.png", i + 1
            out[name] = _figure(dataset, evaluation, panels)
    return dict(sorted(out.items()))
