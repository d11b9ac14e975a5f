"""JSON documents of a batch report: normalised JSON values, no timings, no absolute paths
(docs/methods.md §21). Two runs on the same inputs give the same bytes."""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from typing import Any

#: keys of a command's ``--json`` document that hold wall-clock times or per-frame records:
#: dropped from a task's result (they differ between runs, or are too bulky for a summary)
VOLATILE_KEYS = frozenset({"runtime_ms", "realtime", "solve_ms", "perception_ms", "frames", "steps", "outputs",
                           "wall_s", "duration_wall_s"})


def normalised(doc: Any) -> Any:
    """``doc`` as plain JSON values (numpy converted, NaN/inf -> null, tuples -> lists), the way
    it reads back from JSON: a fresh result and a cached one compare equal."""
    from mavtool.io.output import to_jsonable

    return json.loads(json.dumps(to_jsonable(doc), allow_nan=False, sort_keys=True))


def scrubbed(doc: Any, inputs: Iterable[tuple[str, str]], drop: frozenset[str] = VOLATILE_KEYS) -> Any:
    """``doc`` without the ``drop`` keys (at any depth), every string naming an input (its path,
    or ``LOG:TOPIC`` spec) replaced by its file name: no absolute paths in a report."""
    from mavtool.io.trajsource import split_spec

    names = {}
    for _, spec in inputs:
        path, topic = split_spec(spec)
        short = path.name if topic is None else f"{path.name}:{topic}"  # a LOG:TOPIC keeps its topic
        names[spec] = short
        names[str(path.resolve())] = path.name
        names[str(path)] = path.name
    return _scrub(doc, names, drop)


def _scrub(doc: Any, names: Mapping[str, str], drop: frozenset[str]) -> Any:
    if isinstance(doc, Mapping):
        return {k: _scrub(v, names, drop) for k, v in doc.items() if k not in drop}
    if isinstance(doc, list | tuple):
        return [_scrub(v, names, drop) for v in doc]
    if isinstance(doc, str):
        return names.get(doc, doc)
    return doc


def dumps(doc: Any) -> str:
    """The canonical text of a report document: sorted keys, two-space indent, a final newline."""
    return json.dumps(doc, sort_keys=True, indent=2, allow_nan=False, ensure_ascii=False) + "\n"
