"""The summary ``mavtool info`` prints: topics with type, count, rate, span and role."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mavtool.io.log import Log, open_log
from mavtool.io.stamps import ns_to_s

STAMP_NOTE = (
    "times here are log (record) times; mavtool stamps poses, images and IMU samples "
    "by their header stamps, not by record times"
)


def _s(ns: int | None) -> float | None:
    return None if ns is None else float(ns_to_s(ns))


def log_summary(path: str | Path) -> dict[str, Any]:
    """Summary of a log from its index: kind, start/end/duration (s) and one entry per topic.

    Each topic: name, type (ROS 2 style), count, rate_hz ((count - 1) / span, None below
    two messages), first/last record times (s), span (s) and role.
    """
    with open_log(path) as log:
        return summarize(log, path)


def summarize(log: Log, path: str | Path | None = None) -> dict[str, Any]:
    """:func:`log_summary` of an open log (``path`` as given by the user, default the log's)."""
    topics = []
    for t in log.topics.values():
        span = None if t.first_ns is None or t.last_ns is None else (t.last_ns - t.first_ns) * 1e-9
        rate = (t.count - 1) / span if span and t.count > 1 else None
        topics.append(
            {
                "name": t.name, "type": t.msgtype, "count": t.count, "rate_hz": rate,
                "first": _s(t.first_ns), "last": _s(t.last_ns), "span": span, "role": t.role,
            }
        )
    start, end = _s(log.start_ns), _s(log.end_ns)
    duration = None if log.start_ns is None or log.end_ns is None else (log.end_ns - log.start_ns) * 1e-9
    return {
        "path": str(log.path if path is None else path), "kind": log.kind, "start": start, "end": end,
        "duration": duration, "message_count": log.message_count, "topics": topics, "metadata": log.metadata(),
        "note": STAMP_NOTE,
    }


def render_summary(summary: dict[str, Any]) -> str:
    """The readable terminal table of :func:`log_summary`."""
    from mavtool.table import format_cell, render_table

    rows = [
        [t["name"], t["type"] or "(schemaless)", t["count"], t["rate_hz"], t["span"], t["role"] or "-"]
        for t in summary["topics"]
    ]
    title = (
        f"{summary['path']}: {summary['kind']} log, {summary['message_count']} messages on "
        f"{len(rows)} topics, duration {format_cell(summary['duration'])} s, "
        f"start {_fmt_time(summary['start'])}, end {_fmt_time(summary['end'])}"
    )
    text = render_table(["topic", "type", "count", "rate Hz", "span s", "role"], rows, title)
    if summary["metadata"]:
        text += "\nmetadata: " + ", ".join(sorted(summary["metadata"]))
    return text + f"\nnote: {summary['note']}"


def _fmt_time(t: float | None) -> str:
    return "-" if t is None else f"{t:.6f}"
