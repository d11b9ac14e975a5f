"""Tables in the thesis's layouts, as CSV and LaTeX, from a hand-built summary (docs/methods.md §21)."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from mavtool.report.tables import build_tables, tex_escape, to_tex, write_tables

#: per-trial values: (evaluation, estimator, dataset) -> metric -> values over the trials
TRIALS: dict[tuple[str, str | None, str], dict[str, list[float]]] = {
    ("vio-eval", "S_MSCKF & co|*x*", "V1_02"): {
        "ate.trans.rmse": [0.0712, 0.0655, 0.0701], "ate.rot_deg.rmse": [1.2, 1.1, 1.35],
        "rpe.trans.mean": [0.0842, 0.0851, 0.0839], "rpe.rot_deg.mean": [0.31, 0.29, 0.33],
        "scale_error.mean": [0.0506, 0.0511, 0.0499], "scale_error.variance": [0.0011, 0.0012, 0.0010],
    },
    ("vio-eval", "vins", "MH_04"): {
        "ate.trans.rmse": [0.2], "ate.rot_deg.rmse": [2.5], "rpe.trans.mean": [0.0765], "rpe.rot_deg.mean": [0.4],
        "scale_error.mean": [0.0443], "scale_error.variance": [0.00055],
    },
    ("detect", None, "two_pedestrians"): {
        "eval.tracking.1.position_error": [0.25, 0.27], "eval.tracking.1.velocity_error": [0.41, 0.45],
        "eval.tracking.2.position_error": [0.26, 0.26], "eval.tracking.2.velocity_error": [0.43, 0.44],
    },
    ("sysid", None, "flight_1"): {f"params.{k}": [v] for k, v in (
        ("K_vz", 1.2270), ("K_phi", 1.0181), ("K_theta", 1.0167), ("tau_vz", 0.3367), ("tau_phi", 0.2386),
        ("tau_theta", 0.2386), ("A_x", 0.1840), ("A_y", 0.2007))},
    ("allan", None, "imu_static"): {"gyro.x.noise_density": [1.7e-4, 1.9e-4]},
}


def _nest(flat: dict[str, float]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for path, v in flat.items():
        node = out
        *head, last = path.split(".")
        for part in head:
            node = node.setdefault(part, {})
        node[last] = v
    return out


def make_summary() -> dict[str, Any]:
    """A summary as h8's pipeline builds it; the aggregates by numpy (std ddof=1, NaN -> None for n = 1)."""
    tasks, aggregates = [], []
    for (ev, est, ds), metrics in TRIALS.items():
        n = len(next(iter(metrics.values())))
        for k in range(n):
            tasks.append({"evaluation": ev, "estimator": est, "dataset": ds, "trial": k if n > 1 else None, "status": "ok",
                          "error": None, "cached": False, "result": _nest({m: v[k] for m, v in metrics.items()}),
                          "protocol": {}, "inputs": {}})
        for m, v in metrics.items():
            x = np.array(v)
            aggregates.append({"evaluation": ev, "estimator": est, "dataset": ds, "metric": m, "mean": float(x.mean()),
                               "std": float(x.std(ddof=1)) if len(x) > 1 else None, "median": float(np.median(x)),
                               "min": float(x.min()), "max": float(x.max()), "n": len(x)})
    tasks.append({"evaluation": "vio-eval", "estimator": "vins", "dataset": "MH_05", "trial": None, "status": "failed",
                  "error": "laptop/vins/laptop_vins_MH_05: rpg run folder without stamped_groundtruth.txt", "cached": False,
                  "result": None, "protocol": None, "inputs": {}})
    return {"protocol": {"mavtool_version": "0.1.0", "evaluations": {}}, "tasks": tasks, "aggregates": aggregates, "gates": []}


def test_files_written(tmp_path: Path) -> None:
    paths = write_tables(make_summary(), tmp_path)
    assert [p.name for p in paths] == [
        "table_4_1_scale_error.csv", "table_4_1_scale_error.tex", "table_4_2_accuracy.csv", "table_4_2_accuracy.tex",
        "table_5_1_tracking.csv", "table_5_1_tracking.tex", "table_a_3_sysid.csv", "table_a_3_sysid.tex",
        "allan_all.csv", "allan_all.tex", "detect_all.csv", "detect_all.tex", "sysid_all.csv", "sysid_all.tex",
        "vio-eval_all.csv", "vio-eval_all.tex", "allan_trials.csv", "detect_trials.csv", "sysid_trials.csv",
        "vio-eval_trials.csv"]  # no Table 4-3: no vio task
    assert all(p.parent == tmp_path / "tables" and p.stat().st_size > 0 for p in paths)


def _csv(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def test_csv_rows_and_full_precision(tmp_path: Path) -> None:
    write_tables(make_summary(), tmp_path)
    rows = _csv((tmp_path / "tables" / "table_4_2_accuracy.csv").read_text())
    assert list(rows[0]) == ["estimator", "dataset", "column", "metric", "unit", "mean", "std", "median", "min", "max", "n"]
    assert len(rows) == 2 * 4  # estimator x dataset x metric
    r = next(r for r in rows if r["estimator"] == "S_MSCKF & co|*x*" and r["metric"] == "ate.trans.rmse")
    x = np.array(TRIALS[("vio-eval", "S_MSCKF & co|*x*", "V1_02")]["ate.trans.rmse"])
    assert float(r["mean"]) == float(x.mean()) and float(r["std"]) == float(x.std(ddof=1)) and r["n"] == "3"
    assert r["mean"] == repr(float(x.mean()))
    one = next(r for r in rows if r["estimator"] == "vins" and r["metric"] == "ate.trans.rmse")
    assert one["std"] == "" and one["mean"] == "0.2"
    tracking = _csv((tmp_path / "tables" / "table_5_1_tracking.csv").read_text())
    assert [(r["obstacle"], r["column"]) for r in tracking] == [
        ("1", "Average position error"), ("1", "Average velocity error"), ("2", "Average position error"), ("2", "Average velocity error")]
    trials = _csv((tmp_path / "tables" / "vio-eval_trials.csv").read_text())
    assert len(trials) == 3 * 6 + 1 * 6 + 1  # ok trials x metrics + the failed task
    assert trials[-1]["status"] == "failed" and trials[-1]["error"].startswith("laptop/vins/")
    assert next(r for r in trials if r["trial"] == "1" and r["metric"] == "ate.trans.rmse")["value"] == "0.0655"


def _tex_rows(tex: str) -> list[list[str]]:
    lines = tex.splitlines()
    body = lines[lines.index("\\midrule") + 1:lines.index("\\bottomrule")]
    return [ln.removesuffix(" \\\\").split(" & ") for ln in body]


def test_tex_layout_escaping_and_precision(tmp_path: Path) -> None:
    write_tables(make_summary(), tmp_path)
    tex = (tmp_path / "tables" / "table_4_2_accuracy.tex").read_text()
    lines = tex.splitlines()
    assert lines[1] == "\\begin{tabular}{llrrrrr}" and lines[2] == "\\toprule" and lines[-1] == "\\end{tabular}"
    assert "\\midrule" in lines and "\\bottomrule" in lines
    assert lines[3] == ("Estimator & Dataset & Translational RPE (m) & Rotational RPE (deg) & ATE RMSE (m)"
                        " & ATE rot RMSE (deg) & n \\\\")
    rows = _tex_rows(tex)
    assert rows[0][0] == "S\\_MSCKF \\& co|*x*" and rows[0][1] == "V1\\_02"
    x = np.array(TRIALS[("vio-eval", "S_MSCKF & co|*x*", "V1_02")]["rpe.trans.mean"])
    assert rows[0][2] == f"{x.mean():.5f} $\\pm$ {x.std(ddof=1):.5f}" == "0.08440 $\\pm$ 0.00062"
    assert rows[0][-1] == "3" and rows[1][2] == "0.07650" and rows[1][-1] == "1"
    a3 = _tex_rows((tmp_path / "tables" / "table_a_3_sysid.tex").read_text())
    assert a3 == [["flight\\_1", "1.2270", "1.0181", "1.0167", "0.3367", "0.2386", "0.2386", "0.1840", "0.2007", "1"]]


def test_tex_escape() -> None:
    assert tex_escape("a_b&c%d#e$f{g}~^\\") == ("a\\_b\\&c\\%d\\#e\\$f\\{g\\}\\textasciitilde{}\\textasciicircum{}"
                                               "\\textbackslash{}")


def test_rows_with_different_n_show_n_per_cell() -> None:
    summary = make_summary()
    for a in summary["aggregates"]:
        if a["estimator"] == "vins" and a["metric"] == "rpe.trans.mean":
            a["n"] = 2
            a["std"] = 0.001
    table = next(t for t in build_tables(summary) if t.name == "table_4_2_accuracy")
    vins = _tex_rows(to_tex(table))[1]
    assert vins[2] == "0.07650 $\\pm$ 0.00100 (2)" and vins[4] == "0.20000 (1)" and vins[-1] == "--"
