"""Parameters and checked inputs of a trajectory evaluation, for every caller (docs/methods.md §21).

``mavtool vio-eval``, ``mavtool vio --gt`` and the vio-eval task of ``mavtool report`` resolve
their :class:`~mavtool.metrics.trajectory_eval.EvalParams` and read their trajectories here, so
that one set of options gives one number whichever runs it. The one thing that differs is how a
message names a parameter: each caller passes ``spell`` (``"rpe_delta" -> "--rpe-delta"`` on the
command line, the bare key in a config file), as :func:`mavtool.errors.spell_names` takes it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from mavtool.errors import BadInput, UsageError, spell_names

if TYPE_CHECKING:
    from mavtool.metrics.checks import Side
    from mavtool.metrics.trajectory_eval import EstimateResult, EvalParams
    from mavtool.trajectory import Trajectory

#: how a message names a parameter (None: the bare name)
Spell = Callable[[str], "str | None"]


def option_spelling(name: str) -> str:
    """The command line's spelling of a parameter: ``rpe_delta`` -> ``--rpe-delta``."""
    return "--" + name.replace("_", "-")


def key_spelling(name: str) -> str:
    """A config file's spelling of a parameter: its bare name."""
    return name


def resolve_params(doc: Any, source: str | None, overrides: Mapping[str, Any] | None = None
                   ) -> tuple[EvalParams, frozenset[str]]:
    """The parameters of the YAML document ``doc`` (checked alone; errors name ``source``; no
    ``source``: no document, the defaults) with ``overrides`` (None values skipped) over them, and
    the names given in either. ``n_align: all`` is all poses; ``rpe_unit`` f without a
    ``rpe_delta`` anywhere takes 1 frame, any other unit vio-eval's default delta (0.5 s)."""
    from mavtool.metrics.trajectory_eval import EvalParams

    base = EvalParams.from_document(doc, source) if source is not None else EvalParams()
    given = {str(k) for k in doc} if source is not None and isinstance(doc, Mapping) else set()
    over = {k: v for k, v in (overrides or {}).items() if v is not None}
    given |= set(over)
    if "rpe_delta" not in given:
        unit = over.get("rpe_unit", base.rpe_unit)
        over["rpe_delta"] = 1.0 if unit == "f" else EvalParams.rpe_delta
    return dataclasses.replace(base, **over), frozenset(given)


def frames_for_unstamped(params: EvalParams, given: frozenset[str], gt: str, spell: Spell = option_spelling
                         ) -> tuple[EvalParams, str | None]:
    """A ground truth without stamps (KITTI without times): RPE by frames unless the user chose a
    unit; the parameters and the note that says so (None: nothing changed). UsageError when the
    chosen unit is seconds or the delta is not a whole number of frames."""
    def text(template: str) -> str:  # spelt before the file name goes in: a brace in a path stays
        return spell_names(template, spell)

    head = f"{gt} has no stamps (KITTI without times)"
    if "rpe_unit" in given:
        if params.rpe_unit == "s":
            raise UsageError(head + text(", so RPE cannot go by seconds: give {gt_times}, or {rpe_unit} f (frames)"
                                         " or m (metres)"))
        return params, None
    delta = params.rpe_delta if "rpe_delta" in given else 1.0
    if delta != int(delta):
        raise UsageError(head + text(", so RPE goes by frames, and {rpe_delta} ") + f"{delta:g}"
                         + text(" is not a whole number of frames: give a whole {rpe_delta}, or {gt_times} for seconds"))
    note = (head + f": RPE over {delta:g} frame{'s' if delta != 1 else ''}"
            + text(" ({rpe_unit} f); give {gt_times} for RPE in seconds"))
    return dataclasses.replace(params, rpe_unit="f", rpe_delta=delta), note


def bad_input(spec: str, problem: str, hint: str | None = None) -> BadInput:
    """BadInput on the trajectory ``spec``: its file, or its log and topic."""
    from mavtool.io.trajsource import split_spec

    path, topic = split_spec(spec)
    if topic is None:
        return BadInput(spec, problem, hint=hint)
    return BadInput(path, problem, topic, hint=hint)


def load_checked(spec: str, fmt: str | None, times: str | None, side: Side) -> tuple[Trajectory, list[str]]:
    """The trajectory of ``spec`` (a file or ``LOG:TOPIC``), checked for what the metrics need
    (BadInput naming its file), and the numerical warnings raised while reading it."""
    from mavtool.diagnostics import numeric_warnings
    from mavtool.io.trajsource import load_trajectory
    from mavtool.metrics.checks import EvalInputError, check_poses

    with numeric_warnings() as numeric:
        traj = load_trajectory(spec, fmt, times)  # type: ignore[arg-type]
    try:
        check_poses(traj, side)
    except EvalInputError as exc:
        raise bad_input(spec, exc.problem, exc.hint) from exc
    return traj, list(numeric)


def evaluate_checked(gt_spec: str, gt: Trajectory, est_spec: str, est: Trajectory, params: EvalParams,
                     label: str | None = None, source: str | None = None) -> EstimateResult:
    """:func:`~mavtool.metrics.trajectory_eval.evaluate`, data it is undefined on as BadInput naming
    the file of the side at fault (``source`` defaults to ``est_spec``)."""
    from mavtool.metrics.checks import EvalInputError
    from mavtool.metrics.trajectory_eval import evaluate

    try:
        return evaluate(gt, est, params, label, source=est_spec if source is None else source)
    except EvalInputError as exc:
        raise bad_input(gt_spec if exc.side == "ref" else est_spec, exc.problem, exc.hint) from exc


__all__ = ["bad_input", "evaluate_checked", "frames_for_unstamped", "key_spelling", "load_checked",
           "option_spelling", "resolve_params"]
