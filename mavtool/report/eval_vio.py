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

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mavtool.errors import BadInput, spell_names
from mavtool.report.model import Outcome, Task

if TYPE_CHECKING:
    from mavtool.metrics.trajectory_eval import EvalParams

#: task params that are not EvalParams fields
TASK_KEYS: frozenset[str] = frozenset({"format", "label", "source"})
RPG_PREFIX = "rpg_"


def eval_params(options: Mapping[str, Any], source: str = "vio-eval params") -> tuple[EvalParams, frozenset[str]]:
    """EvalParams of the task's options (the keys of vio-eval's ``--config``, resolved as the command
    resolves it: :func:`mavtool.metrics.eval_inputs.resolve_params`) and the names given;
    ParamError naming ``source``."""
    from mavtool.metrics.eval_inputs import resolve_params

    return resolve_params({k: v for k, v in options.items() if k not in TASK_KEYS and not k.startswith(RPG_PREFIX)},
                          source)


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
    from mavtool.metrics.eval_inputs import evaluate_checked, frames_for_unstamped, key_spelling, load_checked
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
    gt, _ = load_checked(gt_spec, fmt, inputs.get("gt_times"), "ref")
    if "gt_extrinsic" in inputs:
        gt = gt.right_multiplied(read_transform(inputs["gt_extrinsic"]))
    if not gt.stamped:
        params, _note = frames_for_unstamped(params, given, gt_spec, key_spelling)
    est, _ = load_checked(est_spec, fmt, None, "est")
    if "est_extrinsic" in inputs:
        est = est.right_multiplied(read_transform(inputs["est_extrinsic"]))
    r = evaluate_checked(gt_spec, gt, est_spec, est, params, options.get("label"), str(options.get("source", est_spec)))
    result = _spelt(to_jsonable(report_dict(gt_spec, gt, [r], params)["estimates"][0]))
    return Outcome(result=result, protocol=protocol_of(params, result, options, len(gt)))


__all__ = ["eval_params", "protocol_of", "run_vio_eval"]
