"""The vio-eval task of a batch report: one estimate against its ground truth (docs/methods.md §21).

:func:`run_vio_eval` gives exactly the ``estimates[0]`` object of ``mavtool vio-eval GT EST --json``
with the same options: it reads, checks and evaluates through the same library calls
(:func:`~mavtool.metrics.trajectory_eval.evaluate`, :func:`~mavtool.metrics.trajectory_report.report_dict`)
and resolves the parameters the way the command resolves a ``--config`` document. The
``{name}`` remedies in warnings stay bare parameter names (the report's config keys), where the
command spells its own options (``--max-diff``).

Task inputs (roles): ``gt``, ``estimate`` (a file or ``LOG:TOPIC``), optional ``gt_times``,
``gt_extrinsic``, ``est_extrinsic``. Task params: the EvalParams fields (``max_diff`` s,
``t_offset`` s or "auto", ``sync``, ``align``, ``n_align`` (None or "all": all poses),
``rpe_delta`` in ``rpe_unit``, ``all_pairs``, ``scale_k``), ``format`` (tum | euroc | kitti),
``label`` and ``source`` (what the result names the estimate by; default as the command: the
file's name and the spec), and the ``rpg_*`` keys of :mod:`mavtool.report.rpg`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mavtool.errors import BadInput, UsageError, spell_names
from mavtool.report.model import Outcome, Task

if TYPE_CHECKING:
    from mavtool.metrics.checks import Side
    from mavtool.metrics.trajectory_eval import EvalParams
    from mavtool.trajectory import Trajectory

#: task params that are not EvalParams fields
TASK_KEYS: frozenset[str] = frozenset({"format", "label", "source"})
RPG_PREFIX = "rpg_"


def eval_params(options: Mapping[str, Any], source: str = "vio-eval params") -> tuple[EvalParams, frozenset[str]]:
    """EvalParams of the options (as vio-eval resolves its ``--config``: ``n_align: all`` or None is all
    poses, ``rpe_unit: f`` without ``rpe_delta`` is 1 frame) and the names given; ParamError naming ``source``."""
    from mavtool.metrics.trajectory_eval import EvalParams

    doc = {k: v for k, v in options.items() if k not in TASK_KEYS and not k.startswith(RPG_PREFIX)}
    return EvalParams.from_document(doc, source), frozenset(doc)


def frames_for_unstamped(params: EvalParams, given: frozenset[str], gt: str) -> EvalParams:
    """A ground truth without stamps (KITTI without times): RPE by frames unless a unit was given."""
    if "rpe_unit" in given:
        if params.rpe_unit == "s":
            raise UsageError(f"{gt} has no stamps (KITTI without times), so RPE cannot go by seconds:"
                             " give gt_times, or rpe_unit f (frames) or m (metres)")
        return params
    delta = params.rpe_delta if "rpe_delta" in given else 1.0
    if delta != int(delta):
        raise UsageError(f"{gt} has no stamps (KITTI without times), so RPE goes by frames, and rpe_delta {delta:g}"
                         " is not a whole number of frames")
    return dataclasses.replace(params, rpe_unit="f", rpe_delta=delta)


def _bad_input(spec: str, problem: str, hint: str | None = None) -> BadInput:
    from mavtool.io.trajsource import source_path

    path = source_path(spec)
    if path == Path(spec):
        return BadInput(spec, problem, hint=hint)
    return BadInput(path, problem, spec[len(str(path)) + 1:], hint=hint)


def _load(spec: str, fmt: str | None, times: str | None, side: Side) -> Trajectory:
    from mavtool.io.trajsource import load_trajectory
    from mavtool.metrics.checks import EvalInputError, check_poses

    traj = load_trajectory(spec, fmt, times)  # type: ignore[arg-type]
    try:
        check_poses(traj, side)
    except EvalInputError as exc:
        raise _bad_input(spec, exc.problem, exc.hint) from exc
    return traj


def _spelt(doc: Any) -> Any:
    """``doc`` with each ``{name}`` in its warnings as the bare parameter name."""
    if isinstance(doc, dict):
        return {k: [spell_names(w, lambda _n: None) for w in v] if k == "warnings" else _spelt(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_spelt(v) for v in doc]
    return doc


def protocol_of(params: EvalParams, result: Mapping[str, Any], options: Mapping[str, Any], gt_poses: int) -> dict[str, Any]:
    """What a reader needs to reproduce the numbers: the resolved options, the frames aligned, the
    offset used, the ground truth's size and the rpg eval_cfg (when the task came from one)."""
    proto: dict[str, Any] = {
        "align": params.align,
        "n_align": "all" if params.n_align is None else params.n_align,
        "aligned_frames": result["alignment"]["n"],
        "rpe_delta": params.rpe_delta,
        "rpe_unit": params.rpe_unit,
        "rpe_all_pairs": params.all_pairs,
        "max_diff_s": params.max_diff,
        "sync": params.sync,
        "t_offset_s": result["time_offset"]["value"] if "time_offset" in result else params.t_offset,
        "t_offset_auto": params.t_offset == "auto",
        "scale_k": params.scale_k,
        "gt_poses": gt_poses,
    }
    rpg = {k[len(RPG_PREFIX):]: v for k, v in options.items() if k.startswith(RPG_PREFIX) and k != "rpg_missing_gt"}
    if rpg:
        proto["rpg_eval_cfg"] = rpg
    return proto


def run_vio_eval(task: Task) -> Outcome:
    """``estimates[0]`` of ``mavtool vio-eval GT EST --json`` (with the task's options) and its protocol.

    Raises:
        BadInput: a missing or unreadable input, data the metrics are undefined on (naming the file),
            an rpg run folder without ground truth (naming the folder).
        ParamError / UsageError: options out of range.
    """
    from mavtool.io.extrinsics import read_transform
    from mavtool.io.output import to_jsonable
    from mavtool.metrics.checks import EvalInputError
    from mavtool.metrics.trajectory_eval import evaluate
    from mavtool.metrics.trajectory_report import report_dict

    options = task.params_dict()
    inputs = task.inputs_dict()
    if "rpg_missing_gt" in options:
        raise BadInput(options["rpg_missing_gt"], "rpg run folder without stamped_groundtruth.txt (estimates only)")
    for role in ("gt", "estimate"):
        if role not in inputs:
            raise BadInput(None, f"vio-eval task {task.estimator}/{task.dataset}/{task.trial}: no {role!r} input")
    for role, spec in inputs.items():
        if role != "estimate" and role != "gt" and not Path(spec).is_file():
            raise BadInput(spec, f"{role}: no such file")
    params, given = eval_params(options)
    fmt = options.get("format")
    gt_spec, est_spec = inputs["gt"], inputs["estimate"]
    gt = _load(gt_spec, fmt, inputs.get("gt_times"), "ref")
    if "gt_extrinsic" in inputs:
        gt = gt.right_multiplied(read_transform(inputs["gt_extrinsic"]))
    if not gt.stamped:
        params = frames_for_unstamped(params, given, gt_spec)
    est = _load(est_spec, fmt, None, "est")
    if "est_extrinsic" in inputs:
        est = est.right_multiplied(read_transform(inputs["est_extrinsic"]))
    try:
        r = evaluate(gt, est, params, options.get("label"), source=str(options.get("source", est_spec)))
    except EvalInputError as exc:
        raise _bad_input(gt_spec if exc.side == "ref" else est_spec, exc.problem, exc.hint) from exc
    result = _spelt(to_jsonable(report_dict(gt_spec, gt, [r], params)["estimates"][0]))
    return Outcome(result=result, protocol=protocol_of(params, result, options, len(gt)))


__all__ = ["eval_params", "protocol_of", "run_vio_eval"]
