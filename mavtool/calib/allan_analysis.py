"""IMU noise identification by Allan variance: from IMU series to per-axis and combined values.

Pipeline per sensor (accelerometer, gyroscope; each at its own native rate):
NaN check -> removal of exact duplicate messages and of held samples (realsense-ros united
``copy`` topics) -> stamp checks (order, gaps, dropped samples, jitter; gaps refused or
split into gap-free segments whose terms are pooled) -> overlapping ADEV per axis at
``taus_per_decade`` log-spaced taus up to ``max_tau_fraction`` of the longest segment ->
confidence intervals -> reading N, K, B (:mod:`mavtool.calib.allan_fit`) -> combined values.

Units: accelerometer samples m/s^2 (N in m/s^2/sqrt(Hz), K in m/s^3/sqrt(Hz), B in m/s^2);
gyroscope samples rad/s (N rad/s/sqrt(Hz), K rad/s^2/sqrt(Hz), B rad/s). Continuous-time
densities as in thesis Table A-1 and Kalibr; the discrete-time sigmas at rate f are
``N sqrt(f)`` (white, per sample) and ``K / sqrt(f)`` (bias step per sample).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from mavtool.calib.allan import default_taus, overlapping_adev_segments
from mavtool.calib.allan_checks import check_stamps, check_varies
from mavtool.calib.allan_ci import AdevInterval, adev_interval
from mavtool.calib.allan_fit import AxisReading, FitParams, local_slopes, read_axis
from mavtool.diagnostics import collect_numeric_warnings
from mavtool.errors import BadInput
from mavtool.io.imu import ImuSeries, ImuStreams
from mavtool.io.imu_checks import StampReport, check_finite, check_magnitude, remove_duplicates
from mavtool.params import Params, load_yaml, params_from_document, params_from_mapping

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

AXES = ("x", "y", "z")
UNITS: dict[str, dict[str, str]] = {
    "accel": {
        "sample": "m/s^2",
        "white_noise_density": "m/s^2/sqrt(Hz)",
        "random_walk": "m/s^3/sqrt(Hz)",
        "bias_instability": "m/s^2",
        "white_noise_sigma_discrete": "m/s^2",
        "random_walk_sigma_discrete": "m/s^2",
    },
    "gyro": {
        "sample": "rad/s",
        "white_noise_density": "rad/s/sqrt(Hz)",
        "random_walk": "rad/s^2/sqrt(Hz)",
        "bias_instability": "rad/s",
        "white_noise_sigma_discrete": "rad/s",
        "random_walk_sigma_discrete": "rad/s",
    },
}


@dataclass(frozen=True)
class AllanParams(Params):
    """Analysis parameters (defaults: thesis App. A-1 / IEEE Std 952 reading, Stable32 tau range).

    taus_per_decade: log-spaced taus per decade before rounding to integer averaging factors
    (each tau is one pass over the samples: at most 100);
    max_tau_fraction: longest tau as a fraction of the longest gap-free segment (T/4; above
    T/2 no term is left); confidence: level of the ADEV intervals, in (0, 1); gap_factor: an
    interval longer than this times the median is a gap (> 1: the median interval itself is
    never one); gaps: 'split' (pool gap-free segments) or 'refuse'; combine: 'max' or
    'mean' over the axes for the Kalibr values; held_fraction: share of exact row repeats above
    which a sensor of a united topic (or a table) is taken to be held (realsense-ros ``copy``
    repeats 1/3 to 2/3 of the rows; quantised real samples repeat far less often; 1: never).
    """

    LIMITS: ClassVar[Mapping[str, str]] = {
        "taus_per_decade": "[1, 100]",
        "max_tau_fraction": "(0, 0.5]",
        "confidence": "(0, 1)",
        "gap_factor": "> 1",
        "held_fraction": "[0, 1]",
    }

    taus_per_decade: int = 16
    max_tau_fraction: float = 0.25
    confidence: float = 0.683
    gap_factor: float = 1.5
    gaps: Literal["split", "refuse"] = "split"
    combine: Literal["max", "mean"] = "max"
    held_fraction: float = 0.2
    fit: FitParams = field(default_factory=FitParams)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AllanParams:
        return params_from_mapping(cls, d)

    @classmethod
    def from_yaml(cls, path: str | Path) -> AllanParams:
        """From a YAML file: the parameters, or an ``allan`` section holding them.

        Raises BadInput for a file that is not UTF-8 YAML, ParamError (naming the file and the
        dotted key) for a bad value.
        """
        doc = load_yaml(path)
        if isinstance(doc, dict) and "allan" in doc:
            return params_from_document(cls, doc["allan"], path, "allan")
        return params_from_document(cls, doc, path)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Estimate:
    """A value with its ~1-sigma uncertainty (same unit)."""

    value: float
    uncertainty: float


@dataclass(frozen=True)
class Combined:
    """Values combined over the axes ('max' or 'mean'); random_walk None when no axis has one."""

    method: str
    white_noise_density: Estimate | None
    random_walk: Estimate | None
    bias_instability: Estimate
    random_walk_axes: tuple[str, ...]


@dataclass(frozen=True)
class SensorResult:
    """Everything computed for one sensor (accelerometer or gyroscope)."""

    sensor: str
    topic: str | None
    stamps: StampReport
    held_removed: int
    exact_duplicates_removed: int
    taus: FloatArray
    counts: IntArray
    adev: FloatArray
    ci: AdevInterval
    axes: tuple[AxisReading, ...]
    combined: Combined
    warnings: tuple[str, ...] = ()
    """One-line texts on what makes this sensor's result weak (gaps, a line not found or extrapolated)."""

    @property
    def rate_hz(self) -> float:
        return self.stamps.rate_hz

    @property
    def units(self) -> dict[str, str]:
        return UNITS[self.sensor]


@dataclass(frozen=True)
class AllanResult:
    """Both sensors of one input plus what the Kalibr yaml needs."""

    source: str
    united_topic: str | None
    update_rate_hz: float
    accel: SensorResult
    gyro: SensorResult
    params: AllanParams
    warnings: tuple[str, ...] = ()
    """Both sensors' warnings and any numerical warning of the computation."""

    def sensors(self) -> tuple[SensorResult, SensorResult]:
        return self.accel, self.gyro


def _combine(values: list[Estimate], method: str) -> Estimate | None:
    if not values:
        return None
    v = np.array([e.value for e in values])
    u = np.array([e.uncertainty for e in values])
    if method == "max":
        i = int(np.argmax(v))
        return Estimate(float(v[i]), float(u[i]))
    return Estimate(float(v.mean()), float(np.sqrt(np.sum(u**2)) / v.size))


def combine_axes(readings: tuple[AxisReading, ...], method: str) -> Combined:
    """Combine the axes' N, K, B by 'max' (largest axis) or 'mean' (uncertainty of the mean)."""
    white = [Estimate(r.white.value, r.white.uncertainty) for r in readings if r.white is not None]
    rw_axes = tuple(a for a, r in zip(AXES, readings, strict=False) if r.random_walk is not None)
    rw = [Estimate(r.random_walk.value, r.random_walk.uncertainty) for r in readings if r.random_walk is not None]
    bias = [Estimate(r.bias_instability.value, r.bias_instability.uncertainty) for r in readings]
    b = _combine(bias, method)
    assert b is not None
    return Combined(method, _combine(white, method), _combine(rw, method), b, rw_axes)


#: a line read further than this factor (half a decade) outside its fitted tau range is warned about
FAR_EXTRAPOLATION = 10**0.5


def sensor_warnings(sensor: str, stamps: StampReport, readings: tuple[AxisReading, ...], gaps: str) -> tuple[str, ...]:
    """What makes a sensor's result weak: pooled gaps, a -1/2 line not found or read far outside its fit."""
    out: list[str] = []
    if stamps.n_gaps and gaps == "split":
        out.append(
            f"{sensor}: {stamps.n_gaps} gap(s) in the stamps (largest {stamps.largest_gap_s:.3g} s, "
            f"~{stamps.dropped_samples} dropped samples): the Allan deviation pools {len(stamps.segments)} gap-free segments"
        )
    for a, r in zip(AXES, readings, strict=False):
        if r.white is None:
            out.append(f"{sensor} {a}: no -1/2 slope region: white noise density not identifiable "
                       "(was the IMU stationary? is the log long enough?)")
        elif not r.white.tau_lo_s / FAR_EXTRAPOLATION <= r.white.read_tau_s <= r.white.tau_hi_s * FAR_EXTRAPOLATION:
            out.append(f"{sensor} {a}: white noise density read by extrapolating the -1/2 line fitted on "
                       f"tau {r.white.tau_lo_s:.3g}-{r.white.tau_hi_s:.3g} s to tau = {r.white.read_tau_s:g} s "
                       "(more than half a decade beyond the fit)")
    return tuple(out)


def check_not_constant(sensor: str, taus: FloatArray, adev: FloatArray, source: str, topic: str | None) -> None:
    """BadInput when an axis' Allan deviation is zero: its samples do not vary, there is no noise to read."""
    zero = adev <= 0
    if np.any(zero):
        i, k = (int(v[0]) for v in np.nonzero(zero))
        raise BadInput(
            source,
            f"{sensor} {AXES[k]}: the samples do not vary (Allan deviation 0 at tau = {taus[i]:.4g} s): "
            "a constant or coarsely quantised signal has no noise to identify",
            topic,
        )


def analyse_sensor(series: ImuSeries, source: str, params: AllanParams, detect_held: bool = True) -> SensorResult:
    """Stamp checks, ADEV and the reading of one sensor's (n, 3) samples.

    ``detect_held``: look for held (copied) samples; only for united topics and tables, never for
    a sensor's own topic, whose exact repeats are real quantised samples.

    Raises:
        BadInput: NaN, absurd values, stamps going backwards, a refused gap, a record too short
            for two averaging times, an axis whose samples do not vary.
    """
    check_finite(series, source)
    check_magnitude(series, source)
    check_varies(series, source)
    clean = remove_duplicates(series, source, params.held_fraction if detect_held else np.inf)
    stamps = check_stamps(clean.t_ns, source, clean.topic, params.gap_factor, params.gaps)
    longest = max(b - a for a, b in stamps.segments)
    taus = default_taus(longest, stamps.rate_hz, params.taus_per_decade, params.max_tau_fraction)
    if taus.size < 2:
        raise BadInput(
            source,
            f"{clean.sensor}: longest gap-free piece has {longest} samples ({longest / stamps.rate_hz:.3g} s): "
            "too short for an Allan deviation",
            clean.topic,
        )
    pieces = [clean.values[a:b] for a, b in stamps.segments if b - a >= 2]
    taus, adev, counts = overlapping_adev_segments(pieces, stamps.rate_hz, taus)
    check_not_constant(clean.sensor, taus, adev, source, clean.topic)
    m = np.round(taus * stamps.rate_hz)
    n_phase = counts + 2 * m  # one record with the same number of terms
    slopes0 = np.stack([local_slopes(taus, adev[:, k], counts.astype(np.float64), params.fit.slope_window_decades)
                        for k in range(adev.shape[1])], axis=1)
    ci = adev_interval(adev, m[:, None], n_phase[:, None], slopes0, params.confidence)
    readings = tuple(
        read_axis(
            taus,
            adev[:, k],
            AdevInterval(ci.edf[:, k], ci.lower[:, k], ci.upper[:, k], ci.confidence),
            params.fit,
            params.max_tau_fraction,
        )
        for k in range(adev.shape[1])
    )
    return SensorResult(
        sensor=clean.sensor,
        topic=clean.topic,
        stamps=stamps,
        held_removed=clean.held_removed,
        exact_duplicates_removed=clean.exact_duplicates_removed,
        taus=taus,
        counts=counts,
        adev=adev,
        ci=ci,
        axes=readings,
        combined=combine_axes(readings, params.combine),
        warnings=sensor_warnings(clean.sensor, stamps, readings, params.gaps),
    )


def analyse_streams(streams: ImuStreams, params: AllanParams | None = None) -> AllanResult:
    """Analyse both sensors of ``streams``; the Kalibr update rate is the united topic's message
    rate when there is one (or a table's row rate), else the faster sensor's rate.

    numpy's RuntimeWarnings become entries of ``warnings`` (never printed by numpy).
    """
    p = params or AllanParams()
    numeric: list[str] = []
    with collect_numeric_warnings(numeric, streams.source):
        held = streams.united_topic is not None or streams.accel.topic is None
        accel = analyse_sensor(streams.accel, streams.source, p, held)
        gyro = analyse_sensor(streams.gyro, streams.source, p, held)
        if streams.united_topic is not None or streams.accel.topic is None:
            t = streams.accel.t_ns
            span = (t[-1] - t[0]) * 1e-9
            rate = float((t.size - 1) / span) if span > 0 else max(accel.rate_hz, gyro.rate_hz)
        else:
            rate = max(accel.rate_hz, gyro.rate_hz)
    return AllanResult(streams.source, streams.united_topic, rate, accel, gyro, p,
                       (*accel.warnings, *gyro.warnings, *numeric))


def allan_from_path(
    path: str | Path,
    accel_topic: str | None = None,
    gyro_topic: str | None = None,
    imu_topic: str | None = None,
    params: AllanParams | None = None,
    show_progress: bool = False,
) -> AllanResult:
    """Read IMU samples from a log / csv / npz and analyse them (see :func:`analyse_streams`)."""
    from mavtool.io.imu import read_imu

    streams = read_imu(path, accel_topic, gyro_topic, imu_topic, show_progress)
    return analyse_streams(streams, params)
