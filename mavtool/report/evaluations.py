"""The evaluations a batch report runs, by name (docs/methods.md §21).

An evaluation is a top-level function ``Task -> Outcome`` (picklable, deterministic); the runner
resolves the names of :data:`EVALUATIONS` lazily (``"module:function"``), so that a worker imports
only what its tasks need. Callers (and tests) pass their own registry to the runner instead of
changing this one.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping

from mavtool.errors import UsageError
from mavtool.report.model import Outcome, Task

Evaluation = Callable[[Task], Outcome]
#: an entry: the function, or "module:function" imported on first use
Entry = Evaluation | str

EVALUATIONS: dict[str, Entry] = {
    "vio-eval": "mavtool.report.eval_vio:run_vio_eval",
    "allan": "mavtool.report.library_evals:run_allan",
    "detect": "mavtool.report.library_evals:run_detect",
    "calib-mocap": "mavtool.report.library_evals:run_calib_mocap",
    "sysid": "mavtool.report.library_evals:run_sysid",
    "plan-replay": "mavtool.report.library_evals:run_plan_replay",
    "vio": "mavtool.report.library_evals:run_vio",
}


def resolve(entry: Entry) -> Evaluation:
    """The function of a registry entry (imports ``"module:function"``)."""
    if not isinstance(entry, str):
        return entry
    module, _, name = entry.partition(":")
    try:
        fn: Evaluation = getattr(importlib.import_module(module), name)
    except (ModuleNotFoundError, AttributeError) as exc:
        raise UsageError(f"evaluation {entry!r} is not available in this mavtool ({exc})") from exc
    return fn


def lookup(name: str, registry: Mapping[str, Entry] | None = None) -> Evaluation:
    """The evaluation function called ``name`` in ``registry`` (default :data:`EVALUATIONS`)."""
    reg = EVALUATIONS if registry is None else registry
    if name not in reg:
        raise UsageError(f"unknown evaluation {name!r} (known: {', '.join(sorted(reg))})")
    return resolve(reg[name])
