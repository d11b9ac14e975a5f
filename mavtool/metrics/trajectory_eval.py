"""One estimate against its ground truth: association, alignment, ATE, RPE, scale error.

The parameters default to the thesis's (Ch. 4): SE(3) alignment over the first N = 100
associated poses (Eq. 4-3), RPE over 0.5 s non-overlapping sub-trajectories (Eq. 4-5),
scale error over K = 10 sub-trajectories (Eq. 4-4), association by nearest stamp within
10 ms.

Data the metrics are undefined on raise :class:`~mavtool.metrics.checks.EvalInputError`
(naming the trajectory at fault); results that are defined but weak carry ``warnings``
(see :mod:`mavtool.metrics.checks`). No numpy warning escapes: one that still occurs
becomes a warning of the result.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from typing import Any, ClassVar, Literal

import numpy as np

from mavtool.diagnostics import numeric_warnings
from mavtool.metrics.align import ALIGN_MIN_POSES, Alignment, AlignMethod, align
from mavtool.metrics.associate import Associated, SyncMethod, associate
from mavtool.metrics.ate import AteSeries, ate
from mavtool.metrics.checks import (
    EvalInputError,
    NotEnoughMatches,
    alignment_quality,
    alignment_warnings,
    check_poses,
    check_window,
    pair_unstamped,
    rpe_warnings,
    scale_warnings,
)
from mavtool.metrics.error_stats import summarize
from mavtool.metrics.rpe import RpeSeries, RpeUnit, pairs, rpe
from mavtool.metrics.scale import ScaleError, scale_error
from mavtool.metrics.time_offset import TimeOffset, estimate_time_offset
from mavtool.params import Params, load_yaml, params_from_document
from mavtool.trajectory import Trajectory


@dataclasses.dataclass(frozen=True)
class EvalParams(Params):
    """Evaluation options (thesis defaults).

    ``max_diff`` [s] association tolerance (0: equal stamps only); ``t_offset`` [s] added to
    the estimate's stamps (t_gt = t_est + t_offset), or ``"auto"``: estimated per estimate from
    the angular rates (:mod:`mavtool.metrics.time_offset`) and reported in its result; ``n_align`` the first N associated poses the alignment uses (None:
    all), at least what the method needs (:data:`~mavtool.metrics.align.ALIGN_MIN_POSES`:
    3 for se3 / sim3, whose rotation three points off one line fix; 2 for posyaw and scale);
    ``rpe_delta`` > 0 in ``rpe_unit`` (seconds, metres, or a whole number of frames);
    ``scale_k`` >= 1 sub-trajectories.
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "max_diff": ">= 0", "t_offset": "any", "n_align": ">= 2", "rpe_delta": "> 0", "scale_k": ">= 1",
    }

    max_diff: float = 0.01
    t_offset: float | Literal["auto"] = 0.0
    sync: SyncMethod = "nearest"
    align: AlignMethod = "se3"
    n_align: int | None = 100
    rpe_delta: float = 0.5
    rpe_unit: RpeUnit = "s"
    all_pairs: bool = False
    scale_k: int = 10

    def check(self) -> None:
        need = ALIGN_MIN_POSES[self.align]
        self.require(self.n_align is None or self.n_align >= need, "n_align",
                     f"{self.align} alignment needs at least {need} poses (three points off one line fix a rotation;"
                     " two a yaw or a scale), or all poses")
        self.require(self.rpe_unit != "f" or self.rpe_delta == int(self.rpe_delta), "rpe_delta",
                     "must be a whole number of frames when rpe_unit is 'f'")

    @classmethod
    def from_document(cls, doc: Any, source: str | os.PathLike[str]) -> EvalParams:
        """Parameters from a loaded YAML document (``source`` names it in errors).

        Besides the fields: ``n_align: all`` means all poses, and ``rpe_unit: f`` without an
        ``rpe_delta`` means 1 frame.
        """
        if isinstance(doc, Mapping):
            doc = dict(doc)
            if isinstance(doc.get("n_align"), str) and doc["n_align"].strip().lower() == "all":
                doc["n_align"] = None
            if doc.get("rpe_unit") == "f" and "rpe_delta" not in doc:
                doc["rpe_delta"] = 1
        return params_from_document(cls, doc, source)

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> EvalParams:
        """Parameters from a YAML file (see :meth:`from_document`); BadInput / ParamError naming it."""
        return cls.from_document(load_yaml(path), path)


@dataclasses.dataclass(frozen=True)
class EstimateResult:
    """Everything computed for one estimate; ``warnings`` are sentences on weak results."""

    label: str
    source: str
    pairs: Associated
    alignment: Alignment
    est_aligned: Trajectory
    ate: AteSeries
    rpe: RpeSeries
    rpe_params: tuple[float, str, bool]
    scale: ScaleError
    warnings: tuple[str, ...] = ()
    time_offset: TimeOffset | None = None

    @property
    def matched(self) -> int:
        return len(self.pairs.est)

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` entry of this estimate (the README's schema, with ``warnings``: a list, empty when the result is sound)."""
        delta, unit, all_pairs = self.rpe_params
        out: dict[str, Any] = {
            "label": self.label,
            "source": self.source,
            "matched": self.matched,
            **({"time_offset": self.time_offset.to_dict()} if self.time_offset is not None else {}),
            "alignment": self.alignment.to_dict(),
            "ate": {"trans": summarize(self.ate.trans).to_dict(), "rot_deg": summarize(self.ate.rot_deg).to_dict()},
            "rpe": {
                "delta": delta,
                "unit": unit,
                "all_pairs": all_pairs,
                "trans": summarize(self.rpe.trans).to_dict(),
                "rot_deg": summarize(self.rpe.rot_deg).to_dict(),
            },
            "scale_error": self.scale.to_dict(),
        }
        out["warnings"] = list(self.warnings)
        return out


def evaluate(ref: Trajectory, est: Trajectory, params: EvalParams = EvalParams(), label: str | None = None, source: str = "") -> EstimateResult:
    """Evaluate ``est`` against ``ref`` with ``params``.

    Raises:
        EvalInputError: data the metrics are undefined on; ``side`` names the trajectory.
    """
    with numeric_warnings() as numeric:
        result = _evaluate(ref, est, params, label, source)
    if numeric:
        result = dataclasses.replace(result, warnings=(*result.warnings, *numeric))
    return result


def _evaluate(ref: Trajectory, est: Trajectory, params: EvalParams, label: str | None, source: str) -> EstimateResult:
    check_poses(ref, "ref")
    check_poses(est, "est")
    est, notes = pair_unstamped(ref, est)
    need = max(ALIGN_MIN_POSES[params.align], 2)
    if len(ref) < need:
        raise EvalInputError(f"the ground truth has only {len(ref)} pose{'s' if len(ref) != 1 else ''};"
                             f" {params.align} alignment and the metrics need at least {need}", "ref")
    offset = None
    if params.t_offset == "auto":
        if not (ref.stamped and est.stamped):
            raise EvalInputError("t_offset auto needs stamps in both trajectories (KITTI without times has none)")
        offset = estimate_time_offset(ref, est)
    t_offset = offset.value if offset is not None else float(params.t_offset)
    pairs_ = associate(ref, est, params.max_diff, t_offset, params.sync)
    m = len(pairs_.est)
    if m < need and len(est) < need:
        raise NotEnoughMatches(f"the estimate has only {len(est)} pose{'s' if len(est) != 1 else ''} ({m} matched the"
                               f" ground truth); {params.align} alignment and the metrics need at least {need}")
    if m < need:
        raise NotEnoughMatches(
            f"only {m} of {len(est)} poses matched the ground truth within {params.max_diff} s"
            f" (t_offset {t_offset} s; {params.align} alignment and the metrics need {need})",
            hint="check the stamps or raise {max_diff}",
        )
    k = m if params.n_align is None else min(params.n_align, m)
    check_window(pairs_.est.p_W[:k], pairs_.ref.p_W[:k], params.align)
    try:
        al = align(pairs_.est.p_W, pairs_.ref.p_W, params.align, params.n_align)
    except np.linalg.LinAlgError as exc:
        raise EvalInputError(f"the {params.align} alignment failed ({exc})") from exc
    notes += alignment_warnings(alignment_quality(pairs_.est.p_W, pairs_.ref.p_W, al), al.method, m)
    est_al = pairs_.est.transformed(al.R, al.t, al.s) if al.method != "none" else pairs_.est
    unit: RpeUnit = params.rpe_unit
    if unit == "s" and not (pairs_.ref.stamped and pairs_.est.stamped):
        raise NotEnoughMatches("RPE by seconds needs stamps (KITTI without times): give times, or RPE in frames or metres")
    i, j = pairs(est_al, params.rpe_delta, unit, params.all_pairs)
    notes += rpe_warnings(len(i), params.rpe_delta, unit)
    scale = scale_error(pairs_.ref.p_W, est_al.p_W, params.scale_k)
    notes += scale_warnings(scale, m)
    return EstimateResult(
        label=label or est.name,
        source=source,
        pairs=pairs_,
        alignment=al,
        est_aligned=est_al,
        ate=ate(pairs_.ref, est_al),
        rpe=rpe(pairs_.ref, est_al, i, j),
        rpe_params=(params.rpe_delta, unit, params.all_pairs),
        scale=scale,
        warnings=tuple(notes),
        time_offset=offset,
    )


__all__ = ["EstimateResult", "EvalInputError", "EvalParams", "NotEnoughMatches", "evaluate"]
