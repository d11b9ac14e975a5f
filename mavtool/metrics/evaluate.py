"""One estimate against its ground truth: association, alignment, ATE, RPE, scale error.

The parameters default to the thesis's (Ch. 4): SE(3) alignment over the first N = 100
associated poses (Eq. 4-3), RPE over 0.5 s non-overlapping sub-trajectories (Eq. 4-5),
scale error over K = 10 sub-trajectories (Eq. 4-4), association by nearest stamp within
10 ms.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

from mavtool.metrics.align import Alignment, AlignMethod, align
from mavtool.metrics.associate import Associated, SyncMethod, associate
from mavtool.metrics.ate import AteSeries, ate
from mavtool.metrics.rpe import RpeSeries, RpeUnit, pairs, rpe
from mavtool.metrics.scale import ScaleError, scale_error
from mavtool.metrics.stats import summarize
from mavtool.params import params_from_yaml
from mavtool.trajectory import Trajectory


@dataclass(frozen=True)
class EvalParams:
    """Evaluation options (thesis defaults). ``n_align`` None aligns with all poses."""

    max_diff: float = 0.01
    t_offset: float = 0.0
    sync: SyncMethod = "nearest"
    align: AlignMethod = "se3"
    n_align: int | None = 100
    rpe_delta: float = 0.5
    rpe_unit: RpeUnit = "s"
    all_pairs: bool = False
    scale_k: int = 10

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> EvalParams:
        return params_from_yaml(cls, path)


@dataclass(frozen=True)
class EstimateResult:
    """Everything computed for one estimate."""

    label: str
    source: str
    pairs: Associated
    alignment: Alignment
    est_aligned: Trajectory
    ate: AteSeries
    rpe: RpeSeries
    rpe_params: tuple[float, str, bool]
    scale: ScaleError

    @property
    def matched(self) -> int:
        return len(self.pairs.est)

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` entry of this estimate (schema of issue 2)."""
        delta, unit, all_pairs = self.rpe_params
        return {
            "label": self.label,
            "source": self.source,
            "matched": self.matched,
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


class NotEnoughMatches(ValueError):
    """Association left too few pose pairs to evaluate."""


def evaluate(ref: Trajectory, est: Trajectory, params: EvalParams = EvalParams(), label: str | None = None, source: str = "") -> EstimateResult:
    """Evaluate ``est`` against ``ref`` with ``params``."""
    pairs_ = associate(ref, est, params.max_diff, params.t_offset, params.sync)
    if len(pairs_.est) < 2:
        raise NotEnoughMatches(
            f"only {len(pairs_.est)} of {len(est)} poses matched the ground truth within {params.max_diff} s"
            f" (t_offset {params.t_offset} s): check the stamps or raise --max-diff"
        )
    al = align(pairs_.est.p_W, pairs_.ref.p_W, params.align, params.n_align)
    est_al = pairs_.est.transformed(al.R, al.t, al.s) if al.method != "none" else pairs_.est
    unit: RpeUnit = params.rpe_unit
    if unit == "s" and not (ref.stamped and est.stamped):
        raise NotEnoughMatches("RPE by seconds needs stamps: give a KITTI times file or use --rpe-unit f")
    i, j = pairs(est_al, params.rpe_delta, unit, params.all_pairs)
    return EstimateResult(
        label=label or est.name,
        source=source,
        pairs=pairs_,
        alignment=al,
        est_aligned=est_al,
        ate=ate(pairs_.ref, est_al),
        rpe=rpe(pairs_.ref, est_al, i, j),
        rpe_params=(params.rpe_delta, unit, params.all_pairs),
        scale=scale_error(pairs_.ref.p_W, est_al.p_W, params.scale_k),
    )
