"""Checks of IMU series before an Allan analysis: enough samples, the gap policy, a signal that varies."""

from __future__ import annotations

import numpy as np

from mavtool.errors import BadInput
from mavtool.io.imu import ImuSeries, IntArray
from mavtool.io.imu_checks import StampReport, stamp_report


def check_stamps(
    t_ns: IntArray, path: str, topic: str | None, gap_factor: float = 1.5, gaps: str = "split"
) -> StampReport:
    """The stamp report (:func:`mavtool.io.imu_checks.stamp_report`) of a series to analyse.

    gaps: 'split' (the report's gap-free segments are pooled) or 'refuse' (BadInput when there
    is any gap). Raises BadInput for fewer than 3 samples, time going backwards or not
    advancing, or a refused gap.
    """
    n = int(t_ns.size)
    if n < 3:
        raise BadInput(path, f"only {n} samples: too short for any Allan deviation", topic)
    rep = stamp_report(t_ns, path, topic, gap_factor)
    if rep.n_gaps and gaps == "refuse":
        raise BadInput(
            path,
            f"{rep.n_gaps} gap(s) in the stamps (largest {rep.largest_gap_s:.4g} s at {rep.largest_gap_at_s:.6g} s "
            f"from the start, ~{rep.dropped_samples} dropped samples at {1 / rep.dt_median_s:.5g} Hz): "
            "refusing to average over them",
            topic,
            hint="use {gaps} split to pool the gap-free segments",
        )
    if gaps not in ("split", "refuse"):
        raise ValueError(f"gaps must be 'split' or 'refuse', got {gaps!r}")
    return rep


def check_varies(series: ImuSeries, path: str) -> None:
    """BadInput when every sample of the series, or every sample of one axis, is the same value:
    a constant signal has no noise to identify (its Allan deviation is zero)."""
    v = series.values
    if v.shape[0] < 2:
        return
    if bool(np.all(v == v[0])):
        raise BadInput(path, f"{series.sensor}: all {v.shape[0]} samples are equal ({', '.join(f'{x:g}' for x in v[0])}): "
                             "a constant signal has no noise to identify", series.topic)
    stuck = np.flatnonzero(np.all(v == v[0], axis=0))
    if stuck.size:
        k = int(stuck[0])
        raise BadInput(path, f"{series.sensor} {'xyz'[k]}: the samples do not vary (all {v[0, k]:g}): "
                             "a constant signal has no noise to identify", series.topic)
