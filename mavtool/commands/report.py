"""``mavtool report``: many evaluations over many logs and trials, cached, in parallel, aggregated
into one report with gates (docs/methods.md §21).

Exit codes: 0 done, 1 a gate failed (each named on stderr), 2 a usage error (neither or both of
CONFIG and --rpg, a malformed gate or one naming no metric, a bad config key), 3 every task
failed (or bad input: a glob matching nothing), 130 Ctrl-C (the pool or cluster shut down).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from mavtool.commands.options import InputPath
from mavtool.errors import EXIT_BAD_INPUT, GateFailed, UsageError

#: what ``--out DIR`` holds
OUT_FILES = ("summary.json", "junit.xml", "report.md", "report.html")
#: metrics printed per (evaluation, estimator, dataset): these names, or names under these prefixes
#: (at most MAX_ROWS per group, plus every gated metric); every metric is in summary.json
HEADLINE = ("ate.trans.rmse", "ate.rot_deg.rmse", "rpe.trans.mean", "rpe.rot_deg.mean", "scale_error.mean",
            "kalibr.", "eval.", "params.", "T_M_C.translation", "reprojection_px.", "summary.")
MAX_ROWS = 12


def _printed(aggregates: list[dict[str, Any]], gated: set[str]) -> tuple[list[dict[str, Any]], int]:
    from mavtool.report.gates import full_name

    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for a in aggregates:
        groups.setdefault((a["evaluation"], a["estimator"], a["dataset"]), []).append(a)
    shown = []
    for rows in groups.values():
        head = [a for a in rows if any(a["metric"] == h or (h.endswith(".") and a["metric"].startswith(h))
                                       or (not h.endswith(".") and a["metric"].startswith(h + ".")) for h in HEADLINE)]
        pick = (head or rows)[:MAX_ROWS]
        pick += [a for a in rows if a not in pick and full_name(a["evaluation"], a["estimator"], a["dataset"],
                                                                 a["metric"]) in gated]
        shown += pick
    return shown, len(aggregates) - len(shown)


def print_report(summary: dict[str, Any]) -> None:
    """The aggregates (headline metrics), the failed tasks and the gates as tables on stdout."""
    from mavtool.table import render_table

    tasks = summary["tasks"]
    ok = sum(t["status"] == "ok" for t in tasks)
    cached = sum(t["cached"] for t in tasks)
    click.echo(f"mavtool report: {len(tasks)} tasks, {ok} ok, {len(tasks) - ok} failed, {cached} from the cache")
    gated = {g["metric"].rsplit(":", 1)[0] for g in summary["gates"]}
    shown, more = _printed(summary["aggregates"], gated)
    if shown:
        rows = [[a["evaluation"], a["estimator"] or "-", a["dataset"], a["metric"], a["mean"], a["std"], a["median"],
                 a["min"], a["max"], a["n"]] for a in shown]
        click.echo()
        click.echo(render_table(["evaluation", "estimator", "dataset", "metric", "mean", "std", "median", "min", "max",
                                 "n"], rows, title="aggregates over trials (std: sample, ddof 1)"))
        if more:
            click.echo(f"({more} more metrics in summary.json)")
    failed = [t for t in tasks if t["status"] == "failed"]
    if failed:
        click.echo()
        click.echo(render_table(["evaluation", "estimator", "dataset", "trial", "error"],
                                [[t["evaluation"], t["estimator"] or "-", t["dataset"], t["trial"], t["error"]]
                                 for t in failed], title="failed tasks"))
    if summary["gates"]:
        click.echo()
        click.echo(render_table(["gate", "value", "passed", "message"],
                                [[g["expr"], g["value"], "yes" if g["passed"] else "NO", g["message"]]
                                 for g in summary["gates"]], title="gates"))


@click.command("report")
@click.argument("config", required=False, type=InputPath(dir_okay=False))
@click.option("--out", "out_dir", required=True, type=click.Path(path_type=Path),
              help="Folder for summary.json, junit.xml, report.md, report.html and tables/.")
@click.option("--rpg", "rpg_dir", type=InputPath(file_okay=False, path_type=Path),
              help="An rpg_trajectory_evaluation results folder, read as it is (instead of CONFIG).")
@click.option("--json", "json_path", type=click.Path(path_type=Path), help="Also write summary.json here.")
@click.option("--fail-if", "fail_if", multiple=True, metavar="EXPR",
              help="Gate, e.g. 'vio-eval.S-MSCKF.V1_02.ate.trans.rmse > 0.3' (repeatable; :max etc. for another "
                   "statistic than the mean over trials).")
@click.option("--scheduler", metavar="ADDRESS|local",
              help="Run on a Dask cluster: tcp://HOST:8786 (a running scheduler) or 'local' (a LocalCluster of "
                   "--workers processes).  [default: a local process pool]")
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes (1: in this process).  [default: all cores]")
@click.option("--cache", "cache_dir", type=click.Path(path_type=Path),
              help="Cache folder.  [default: $XDG_CACHE_HOME/mavtool/report or ~/.cache/mavtool/report]")
@click.option("--no-cache", is_flag=True, help="Compute every task (and store nothing).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def report(config: str | None, out_dir: Path, rpg_dir: Path | None, json_path: Path | None, fail_if: tuple[str, ...],
           scheduler: str | None, workers: int | None, cache_dir: Path | None, no_cache: bool, quiet: bool) -> int:
    """Evaluate everything CONFIG (YAML) names, or the rpg results folder --rpg, and write one report.

    Tasks (one evaluation of one trial of one estimator on one dataset) run in parallel, each
    cached under the hash of its inputs' contents and parameters; a re-run recomputes only what
    changed. Results are aggregated per estimator and dataset over trials (mean, std, median, min,
    max); gates (--fail-if, and the config's gates) give exit 1. A failed task is reported with its
    error and does not stop the others; exit 3 only when every task failed.
    """
    from mavtool.io.output import Output, atomic_write, guard_outputs
    from mavtool.progress import progress
    from mavtool.report.cache import ResultCache, default_cache_dir
    from mavtool.report.document import dumps
    from mavtool.report.gates import parse_gate
    from mavtool.report.pipeline import write_outputs
    from mavtool.report.runner import RunnerSpec, run_tasks
    from mavtool.report.summary import build_summary

    if (config is None) == (rpg_dir is None):
        raise UsageError("give CONFIG (a report YAML) or --rpg DIR, exactly one of them")
    if no_cache and cache_dir is not None:
        raise UsageError("--cache and --no-cache contradict each other")
    if scheduler is not None and scheduler != "local" and "://" not in scheduler:
        raise UsageError(f"--scheduler {scheduler!r}: give a Dask address like tcp://HOST:8786, or 'local'")
    guard_outputs([config, rpg_dir], [Output("--out", out_dir, kind="dir", names=OUT_FILES), Output("--json", json_path)])
    gates = [parse_gate(e) for e in fail_if]
    if config is not None:
        from mavtool.report.config import load_config

        cfg = load_config(config)
        tasks = list(cfg.tasks)
        gates += [parse_gate(e, f"{config}: gates:") for e in cfg.gates]
    else:
        try:
            from mavtool.report.rpg import tasks_from_rpg
        except ModuleNotFoundError as exc:
            raise UsageError("--rpg needs mavtool.report.rpg, which this mavtool does not have") from exc
        assert rpg_dir is not None
        tasks = tasks_from_rpg(rpg_dir)
    if not tasks:
        raise UsageError("nothing to evaluate: the config or the rpg folder names no task")

    cache = ResultCache(None if no_cache else (cache_dir or default_cache_dir()))
    records = run_tasks(tasks, cache, RunnerSpec(scheduler, workers),
                        progress=lambda it, n: progress(it, n, "report", enabled=not quiet))
    summary = build_summary(records, gates)
    written = write_outputs(summary, out_dir)
    if json_path is not None:
        with atomic_write(json_path) as fh:
            fh.write(dumps(summary))
    print_report(summary)
    for note in written.skipped:
        click.echo(f"mavtool: note: {note}", err=True)
    if all(t["status"] == "failed" for t in summary["tasks"]):
        first = summary["tasks"][0]["error"]
        click.echo(f"mavtool: error: every task failed ({len(tasks)}); the first: {first}", err=True)
        return EXIT_BAD_INPUT
    failed = [g for g in summary["gates"] if not g["passed"]]
    for g in failed:
        click.echo(f"mavtool: gate failed: {g['message']}", err=True)
    if failed:
        raise GateFailed(f"{len(failed)} of {len(summary['gates'])} gates failed")
    return 0
