"""Checks of IMU series: stamps (order, gaps, dropped samples, jitter), duplicates and held
samples of a united topic, NaN and values no IMU measures.

A united topic made by realsense-ros ``unite_imu_method: copy`` repeats the last value of the
slower sensor at every sample of the other one. A sensor of a united topic (or of a table)
whose rows repeat the previous row exactly (all three axes) in more than ``held_fraction`` of
the samples is taken to be held: the repeats are removed and each value keeps the stamp of
its first appearance (the very first row is dropped too: its value may have been sampled
before the united topic started).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mavtool.errors import BadInput
from mavtool.io.imu import ImuSeries, IntArray


@dataclass(frozen=True)
class StampReport:
    """Checks of one series' stamps.

    rate_hz: mean sample rate inside the gap-free segments; dt_median_s: median interval;
    jitter_rel: std / median of the intervals that are not gaps; gaps: intervals longer than
    ``gap_factor`` x median; dropped_samples: sum over gaps of round(gap / median) - 1;
    segments: [start, stop) sample indices of the gap-free pieces.
    """

    n_samples: int
    duration_s: float
    rate_hz: float
    dt_median_s: float
    jitter_rel: float
    n_gaps: int
    largest_gap_s: float
    largest_gap_at_s: float | None
    dropped_samples: int
    gap_factor: float
    segments: tuple[tuple[int, int], ...]

    def as_dict(self) -> dict[str, Any]:
        return {
            "n_samples": self.n_samples,
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz,
            "dt_median_s": self.dt_median_s,
            "jitter_rel": self.jitter_rel,
            "n_gaps": self.n_gaps,
            "largest_gap_s": self.largest_gap_s,
            "largest_gap_at_s": self.largest_gap_at_s,
            "dropped_samples": self.dropped_samples,
            "gap_factor": self.gap_factor,
            "n_segments": len(self.segments),
            "longest_segment_s": max((b - a - 1) for a, b in self.segments) * self.dt_median_s
            if self.segments
            else 0.0,
        }


def remove_duplicates(series: ImuSeries, path: str, held_fraction: float) -> ImuSeries:
    """Drop exact duplicate messages (same stamp and values) and held samples of a united topic.

    Raises BadInput when two different samples share a stamp.
    """
    t, v = series.t_ns, series.values
    if t.size < 2:
        return series
    same_row = np.all(v[1:] == v[:-1], axis=1)
    same_t = t[1:] == t[:-1]
    clash = same_t & ~same_row
    if np.any(clash):
        i = int(np.flatnonzero(clash)[0]) + 1
        raise BadInput(
            path, f"two different samples share the stamp {t[i] * 1e-9:.9f} s (sample {i}): time does not advance",
            series.topic,
        )
    exact = same_t & same_row
    keep = np.concatenate([[True], ~exact])
    n_exact = int(exact.sum())
    held = 0
    rep = same_row & ~same_t
    if rep.size and rep.mean() > held_fraction:
        keep &= np.concatenate([[True], ~rep])
        # the first row of a united topic may carry a value sampled before the topic started
        # (stamped too late): only later values appear at their own sample stamp
        keep[0] = False
        held = int(rep.sum()) + 1
    if n_exact == 0 and held == 0:
        return series
    return ImuSeries(series.sensor, series.topic, t[keep], v[keep], held, n_exact)


def stamp_report(t_ns: IntArray, path: str, topic: str | None, gap_factor: float = 1.5) -> StampReport:
    """Order, gaps, dropped samples and jitter of stamps (int ns, one sensor, at least 2).

    Raises BadInput when there are fewer than 2 stamps, or time goes backwards or does not advance.
    """
    n = int(t_ns.size)
    if n < 2:
        raise BadInput(path, f"only {n} samples: no interval between stamps", topic)
    dt = np.diff(t_ns)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        i = int(back[0])
        what = "goes backwards" if dt[i] < 0 else "does not advance"
        raise BadInput(
            path,
            f"time {what} at sample {i + 1}: stamp {t_ns[i + 1] * 1e-9:.9f} s after {t_ns[i] * 1e-9:.9f} s",
            topic,
        )
    dt_s = dt * 1e-9
    med = float(np.median(dt_s))
    is_gap = dt_s > gap_factor * med
    n_gaps = int(is_gap.sum())
    t0 = t_ns[0]
    largest = float(dt_s.max())
    largest_at = float((t_ns[int(np.argmax(dt_s))] - t0) * 1e-9) if n_gaps else None
    dropped = int(np.sum(np.maximum(np.round(dt_s[is_gap] / med) - 1, 0)))
    cuts = np.flatnonzero(is_gap) + 1
    starts = np.concatenate([[0], cuts])
    stops = np.concatenate([cuts, [n]])
    segments = tuple((int(a), int(b)) for a, b in zip(starts.tolist(), stops.tolist(), strict=True))
    good = dt_s[~is_gap]
    rate = float(1.0 / good.mean()) if good.size else float("nan")
    jitter = float(good.std() / med) if good.size else float("nan")
    return StampReport(
        n_samples=n,
        duration_s=float((t_ns[-1] - t0) * 1e-9),
        rate_hz=rate,
        dt_median_s=med,
        jitter_rel=jitter,
        n_gaps=n_gaps,
        largest_gap_s=largest if n_gaps else 0.0,
        largest_gap_at_s=largest_at,
        dropped_samples=dropped,
        gap_factor=gap_factor,
        segments=segments,
    )


def check_finite(series: ImuSeries, path: str) -> None:
    """BadInput naming the first sample with NaN or inf."""
    bad = ~np.all(np.isfinite(series.values), axis=1)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise BadInput(
            path,
            f"{series.sensor} sample {i} (stamp {series.t_ns[i] * 1e-9:.9f} s) is NaN or inf "
            f"({int(bad.sum())} such samples)",
            series.topic,
        )


#: |value| above which a sample is not a measurement (accel m/s^2 ~ 10^4 g, gyro rad/s ~ 1600 rev/s)
ABSURD = {"accel": 1e5, "gyro": 1e4}


def check_magnitude(series: ImuSeries, path: str) -> None:
    """BadInput naming the first sample whose magnitude no IMU measures (:data:`ABSURD`)."""
    limit = ABSURD.get(series.sensor, 1e5)
    big = np.any(np.abs(series.values) > limit, axis=1)
    if np.any(big):
        i = int(np.flatnonzero(big)[0])
        unit = "m/s^2" if series.sensor == "accel" else "rad/s"
        raise BadInput(
            path,
            f"{series.sensor} sample {i} (stamp {series.t_ns[i] * 1e-9:.9f} s) is {np.abs(series.values[i]).max():.3g} "
            f"{unit}: not a measurement (above {limit:g} {unit}; {int(big.sum())} samples above it)",
            series.topic,
        )
