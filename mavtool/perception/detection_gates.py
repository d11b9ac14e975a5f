"""The pass/fail gates of a detection run against obstacle ground truth."""

from __future__ import annotations

from mavtool.errors import GateFailed
from mavtool.perception.run import DetectionRun

#: the facades a facade gate checks (the ones the camera sees of an obstacle ahead)
GATED_FACADES = ("front", "left", "right", "top")


def check_gates(
    run: DetectionRun, max_facade: float | None = None, max_position: float | None = None,
    max_velocity: float | None = None,
) -> None:
    """GateFailed naming every obstacle over a bound: the mean |error| of its front, left, right
    and top facades over ``max_facade`` (m), its average track position error over
    ``max_position`` (m) or velocity error over ``max_velocity`` (m/s); an obstacle never
    tracked (NaN error) fails a tracking gate, and any gate fails a run without ground truth.
    None: no such gate."""
    bad = []
    if max_facade is not None and run.facades is not None:
        for oid, s in run.facades.summary().items():
            for name in GATED_FACADES:
                if not s[name]["mean_abs"] <= max_facade:
                    bad.append(f"obstacle {oid} {name} facade {s[name]['mean_abs']:.3f} m > {max_facade} m")
    if run.tracking is not None:
        for oid, t in run.tracking.summary().items():
            # 'not <=' also fails a NaN error: an obstacle that was never tracked
            if max_position is not None and not t["position_error"] <= max_position:  # type: ignore[operator]
                bad.append(f"obstacle {oid} position error {t['position_error']:.3f} m > {max_position} m")
            if max_velocity is not None and not t["velocity_error"] <= max_velocity:  # type: ignore[operator]
                bad.append(f"obstacle {oid} velocity error {t['velocity_error']:.3f} m/s > {max_velocity} m/s")
    if (max_facade is not None or max_position is not None or max_velocity is not None) and not run.has_truth:
        bad.append("no obstacle ground truth in the log to check the gates against")
    if bad:
        raise GateFailed("; ".join(bad))
