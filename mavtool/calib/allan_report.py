"""JSON, csv and terminal table of an Allan analysis.

JSON keys (stable; units in ``units``; null where a value does not exist)::

    {"source", "united_topic", "params": {...},
     "accel" | "gyro": {
        "topic", "units": {...}, "rate_hz", "n_samples", "duration_s",
        "held_samples_removed", "exact_duplicates_removed",
        "stamp_checks": {n_samples, duration_s, rate_hz, dt_median_s, jitter_rel, n_gaps,
                         largest_gap_s, largest_gap_at_s, dropped_samples, gap_factor,
                         n_segments, longest_segment_s},
        "axes": {"x"|"y"|"z": {
            "white_noise_density": {"value", "uncertainty", "fit_tau_range": [lo, hi], "read_tau_s",
                                    "n_fit_points", "extrapolated"} | null,
            "random_walk": {same keys} | null,
            "random_walk_needed_log_s": null | s, "random_walk_note": null | str,
            "bias_instability": {"value", "uncertainty", "tau_s", "min_adev", "at_end"},
            "discrete": {"white_noise_sigma", "random_walk_sigma"}}},
        "combined": {"method", "white_noise_density": {"value", "uncertainty"} | null,
                     "random_walk": {...} | null, "random_walk_axes": [...],
                     "bias_instability": {...}, "discrete": {...}},
        "curve": {"tau_s": [...], "n_terms": [...], "adev": {"x": [...], ...},
                  "adev_lower": {...}, "adev_upper": {...}, "confidence"}},
     "kalibr": {the six Kalibr keys, "combine"},
     "warnings": [one-line texts: gaps pooled, a -1/2 line not found or read far outside its fit, numerical warnings]}

``uncertainty`` is ~1 sigma in the value's unit (see :mod:`mavtool.calib.allan_fit`).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from mavtool.calib.allan_analysis import AXES, AllanResult, Estimate, SensorResult
from mavtool.calib.allan_fit import LineFit
from mavtool.calib.allan_kalibr import kalibr_values
from mavtool.io.output import atomic_write


def _line(fit: LineFit | None) -> dict[str, Any] | None:
    if fit is None:
        return None
    return {
        "value": fit.value,
        "uncertainty": fit.uncertainty,
        "fit_tau_range": [fit.tau_lo_s, fit.tau_hi_s],
        "read_tau_s": fit.read_tau_s,
        "n_fit_points": fit.n_points,
        "extrapolated": fit.extrapolated,
    }


def _est(e: Estimate | None) -> dict[str, float] | None:
    return None if e is None else {"value": e.value, "uncertainty": e.uncertainty}


def _discrete(white: float | None, rw: float | None, rate: float) -> dict[str, float | None]:
    return {
        "white_noise_sigma": None if white is None else white * np.sqrt(rate),
        "random_walk_sigma": None if rw is None else rw / np.sqrt(rate),
    }


def sensor_to_json(s: SensorResult) -> dict[str, Any]:
    """The JSON block of one sensor (see the module docstring)."""
    axes: dict[str, Any] = {}
    for name, r in zip(AXES, s.axes, strict=False):
        bi = r.bias_instability
        axes[name] = {
            "white_noise_density": _line(r.white),
            "random_walk": _line(r.random_walk),
            "random_walk_needed_log_s": r.random_walk_needed_log_s,
            "random_walk_note": r.random_walk_note,
            "bias_instability": {
                "value": bi.value,
                "uncertainty": bi.uncertainty,
                "tau_s": bi.tau_s,
                "min_adev": bi.min_adev,
                "at_end": bi.at_end,
            },
            "discrete": _discrete(
                None if r.white is None else r.white.value,
                None if r.random_walk is None else r.random_walk.value,
                s.rate_hz,
            ),
        }
    c = s.combined
    return {
        "topic": s.topic,
        "units": s.units,
        "rate_hz": s.rate_hz,
        "n_samples": s.stamps.n_samples,
        "duration_s": s.stamps.duration_s,
        "held_samples_removed": s.held_removed,
        "exact_duplicates_removed": s.exact_duplicates_removed,
        "stamp_checks": s.stamps.as_dict(),
        "axes": axes,
        "combined": {
            "method": c.method,
            "white_noise_density": _est(c.white_noise_density),
            "random_walk": _est(c.random_walk),
            "random_walk_axes": list(c.random_walk_axes),
            "bias_instability": _est(c.bias_instability),
            "discrete": _discrete(
                None if c.white_noise_density is None else c.white_noise_density.value,
                None if c.random_walk is None else c.random_walk.value,
                s.rate_hz,
            ),
        },
        "curve": {
            "tau_s": s.taus,
            "n_terms": s.counts,
            "adev": {a: s.adev[:, k] for k, a in enumerate(AXES[: s.adev.shape[1]])},
            "adev_lower": {a: s.ci.lower[:, k] for k, a in enumerate(AXES[: s.adev.shape[1]])},
            "adev_upper": {a: s.ci.upper[:, k] for k, a in enumerate(AXES[: s.adev.shape[1]])},
            "confidence": s.ci.confidence,
        },
    }


def result_to_json(result: AllanResult, rostopic: str | None = None) -> dict[str, Any]:
    """The whole JSON document (see the module docstring)."""
    return {
        "source": result.source,
        "united_topic": result.united_topic,
        "params": result.params.as_dict(),
        "accel": sensor_to_json(result.accel),
        "gyro": sensor_to_json(result.gyro),
        "kalibr": {**kalibr_values(result, rostopic), "combine": result.params.combine},
        "warnings": list(result.warnings),
    }


def write_curve_csv(path: str | os.PathLike[str], s: SensorResult) -> None:
    """csv of tau_s, n_terms, adev_x..z and the confidence bounds per axis (unit of the samples)."""
    cols = ["tau_s", "n_terms"]
    data = [s.taus, s.counts.astype(np.float64)]
    for k, a in enumerate(AXES[: s.adev.shape[1]]):
        cols += [f"adev_{a}", f"adev_{a}_lower", f"adev_{a}_upper"]
        data += [s.adev[:, k], s.ci.lower[:, k], s.ci.upper[:, k]]
    table = np.column_stack(data)
    with atomic_write(path) as fh:
        fh.write(f"# {s.sensor} overlapping Allan deviation [{s.units['sample']}], "
                 f"{s.ci.confidence:.3g} confidence bounds\n")
        fh.write(",".join(cols) + "\n")
        np.savetxt(fh, table, delimiter=",", fmt="%.10g")


def _fmt_range(fit: LineFit | None) -> str:
    return "-" if fit is None else f"{fit.tau_lo_s:.3g}-{fit.tau_hi_s:.3g}"


def summary_tables(result: AllanResult, rostopic: str | None = None) -> str:
    """Readable tables: per-axis values with uncertainties and fit ranges, combined and Kalibr."""
    from mavtool.table import render_table

    header = ["sensor", "axis", "N (white)", "+-", "fit tau [s]", "K (walk)", "+-", "fit tau [s]",
              "B (bias inst.)", "tau_B [s]"]
    rows: list[list[object]] = []
    notes: list[str] = []
    for s in result.sensors():
        for a, r in zip(AXES, s.axes, strict=False):
            rows.append([
                s.sensor, a,
                None if r.white is None else r.white.value, None if r.white is None else r.white.uncertainty,
                _fmt_range(r.white),
                None if r.random_walk is None else r.random_walk.value,
                None if r.random_walk is None else r.random_walk.uncertainty,
                _fmt_range(r.random_walk),
                r.bias_instability.value, r.bias_instability.tau_s,
            ])
            if r.white is None:
                notes.append(f"{s.sensor} {a}: no -1/2 slope region: white noise density not identifiable "
                             "(was the IMU stationary? is the log long enough?)")
            if r.random_walk_note:
                notes.append(f"{s.sensor} {a}: {r.random_walk_note}")
        c = s.combined
        rows.append([
            s.sensor, c.method,
            None if c.white_noise_density is None else c.white_noise_density.value,
            None if c.white_noise_density is None else c.white_noise_density.uncertainty, "",
            None if c.random_walk is None else c.random_walk.value,
            None if c.random_walk is None else c.random_walk.uncertainty, "",
            c.bias_instability.value, None,
        ])
    out = [render_table(header, rows, "IMU noise (continuous time): accel N m/s^2/sqrt(Hz), K m/s^3/sqrt(Hz), "
                                      "B m/s^2; gyro N rad/s/sqrt(Hz), K rad/s^2/sqrt(Hz), B rad/s")]
    srows: list[list[object]] = []
    for s in result.sensors():
        st = s.stamps
        srows.append([s.sensor, s.topic or "-", st.n_samples, st.duration_s, st.rate_hz, st.jitter_rel, st.n_gaps,
                      st.dropped_samples, len(st.segments), s.held_removed])
    out.append(render_table(["sensor", "topic", "samples", "duration [s]", "rate [Hz]", "jitter", "gaps",
                             "dropped", "segments", "held removed"], srows, "Stamps"))
    k = kalibr_values(result, rostopic)
    f = k["update_rate"]
    drows: list[list[object]] = []
    for s in result.sensors():
        c = s.combined
        d = _discrete(None if c.white_noise_density is None else c.white_noise_density.value,
                      None if c.random_walk is None else c.random_walk.value, f)
        drows.append([s.sensor, s.units["sample"], d["white_noise_sigma"], d["random_walk_sigma"]])
    out.append(render_table(["sensor", "unit", "white sigma_d = N sqrt(f)", "bias step sigma_bd = K/sqrt(f)"], drows,
                            f"Discrete-time sigmas at f = {f:.6g} Hz ({result.params.combine} over axes)"))
    krows = [[key, k[key]] for key in k]
    out.append(render_table(["kalibr key", "value"], krows, f"Kalibr imu.yaml (axes combined: {result.params.combine})"))
    if notes:
        out.append("\n".join(notes))
    return "\n\n".join(out)
