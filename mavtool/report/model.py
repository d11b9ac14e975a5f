"""The unit of work of a batch report: a :class:`Task` (one evaluation of one estimator's trial on
one dataset) and its :class:`Outcome` (docs/methods.md §21).

A task names its inputs by path (or ``LOG:TOPIC`` spec) and its parameters as sorted
``(key, JSON-able value)`` pairs, so that it is hashable, picklable and identical in every
process or Dask worker that runs it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Task:
    """One evaluation to run.

    ``evaluation`` is a name of :data:`mavtool.report.evaluations.EVALUATIONS` ("vio-eval",
    "allan", "detect", "calib-mocap", "sysid", "plan-replay", "vio"); ``dataset`` the dataset's
    name (e.g. ``"V1_02"``); ``estimator`` the estimator's name (rpg: the algorithm folder's
    name), None for evaluations without one; ``trial`` the trial number (rpg: ``N`` of
    ``stamped_traj_estimate<N>.txt``), None for a single run. ``inputs`` are ``(role, path or
    spec)`` pairs in role order (e.g. ``("gt", p)``, ``("estimate", p or "LOG:TOPIC")``);
    ``params`` sorted ``(key, JSON-able value)`` pairs.
    """

    evaluation: str
    dataset: str
    estimator: str | None = None
    trial: int | None = None
    inputs: tuple[tuple[str, str], ...] = ()
    params: tuple[tuple[str, Any], ...] = ()

    def params_dict(self) -> dict[str, Any]:
        """The parameters as a dict."""
        return dict(self.params)

    def inputs_dict(self) -> dict[str, str]:
        """The inputs as a dict role -> path or spec."""
        return dict(self.inputs)

    def sort_key(self) -> tuple[str, str, str, int]:
        """The order of tasks in a summary: (evaluation, estimator, dataset, trial), None first."""
        return (self.evaluation, self.estimator or "", self.dataset, -1 if self.trial is None else self.trial)


def make_params(params: Mapping[str, Any] | None) -> tuple[tuple[str, Any], ...]:
    """``params`` as the sorted, hashable pairs of :attr:`Task.params` (lists become tuples)."""
    return tuple(sorted((str(k), _freeze(v)) for k, v in (params or {}).items()))


def _freeze(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    if isinstance(value, Mapping):
        return tuple(sorted((str(k), _freeze(v)) for k, v in value.items()))
    return value


@dataclass(frozen=True)
class Outcome:
    """What an evaluation function returns.

    ``result`` is JSON-able (for vio-eval the ``estimates[i]`` object of ``vio-eval --json``);
    ``protocol`` is JSON-able too: what a reader needs to reproduce the number (for vio-eval the
    alignment type, N aligned frames, RPE delta and unit, association max_diff, t_offset, ...),
    with no absolute paths and no timings.
    """

    result: dict[str, Any]
    protocol: dict[str, Any]
