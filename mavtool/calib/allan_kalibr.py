"""Kalibr ``imu.yaml`` from an Allan analysis.

Keys exactly as Kalibr reads them: accelerometer_noise_density [m/s^2/sqrt(Hz)],
accelerometer_random_walk [m/s^3/sqrt(Hz)], gyroscope_noise_density [rad/s/sqrt(Hz)],
gyroscope_random_walk [rad/s^2/sqrt(Hz)], rostopic, update_rate [Hz]. The densities are
continuous-time (Kalibr discretises them itself with update_rate): N is the -1/2 line at
tau = 1 s, K the +1/2 line at tau = 3 s (IEEE Std 952). Axes are combined by the analysis'
``combine`` parameter ('max': the largest axis, 'mean': the average), stated in the file.
A random walk that could not be identified is written as ``null`` with the reason.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from mavtool.calib.allan_analysis import AllanResult, SensorResult
from mavtool.io.output import atomic_write

KALIBR_KEYS = (
    "accelerometer_noise_density",
    "accelerometer_random_walk",
    "gyroscope_noise_density",
    "gyroscope_random_walk",
    "rostopic",
    "update_rate",
)


def kalibr_rostopic(result: AllanResult, rostopic: str | None = None) -> str:
    """The topic for Kalibr: as given, else the united topic, else the gyro topic, else /imu0."""
    if rostopic:
        return rostopic
    if result.united_topic:
        return result.united_topic
    return result.gyro.topic or "/imu0"


def kalibr_values(result: AllanResult, rostopic: str | None = None) -> dict[str, Any]:
    """The six Kalibr values (floats; None for an unidentified random walk)."""
    a, g = result.accel.combined, result.gyro.combined
    return {
        "accelerometer_noise_density": None if a.white_noise_density is None else a.white_noise_density.value,
        "accelerometer_random_walk": None if a.random_walk is None else a.random_walk.value,
        "gyroscope_noise_density": None if g.white_noise_density is None else g.white_noise_density.value,
        "gyroscope_random_walk": None if g.random_walk is None else g.random_walk.value,
        "rostopic": kalibr_rostopic(result, rostopic),
        "update_rate": float(result.update_rate_hz),
    }


def discrete_sigmas(sensor: SensorResult, rate_hz: float) -> dict[str, float | None]:
    """Discrete-time sigmas at ``rate_hz``: white N sqrt(f) and bias step K / sqrt(f) (sample unit)."""
    c = sensor.combined
    return {
        "white_noise_sigma": None if c.white_noise_density is None else c.white_noise_density.value * np.sqrt(rate_hz),
        "random_walk_sigma": None if c.random_walk is None else c.random_walk.value / np.sqrt(rate_hz),
    }


def _num(v: float | None) -> str:
    return "null" if v is None else f"{v:.6e}"


def kalibr_yaml_text(result: AllanResult, rostopic: str | None = None) -> str:
    """The imu.yaml text with unit comments, the combination rule and the discrete sigmas."""
    v = kalibr_values(result, rostopic)
    f = v["update_rate"]
    da, dg = discrete_sigmas(result.accel, f), discrete_sigmas(result.gyro, f)
    method = result.params.combine
    how = "the largest of the x, y, z values" if method == "max" else "the average of the x, y, z values"
    lines = [
        f"# Kalibr IMU noise model written by mavtool allan from {result.source}",
        "# Continuous-time densities (Kalibr convention): noise density = the -1/2 line of the",
        "# overlapping Allan deviation read at tau = 1 s; random walk = the +1/2 line read at tau = 3 s",
        "# (IEEE Std 952: sigma(tau) = K sqrt(tau / 3)).",
        f"# Axes combined: {method} ({how}).",
        f"# Discrete-time sigmas at update_rate = {f:.6g} Hz (not read by Kalibr, for reference):",
        f"#   accelerometer white sigma_d = N sqrt(f) = {_num(da['white_noise_sigma'])} m/s^2, "
        f"bias step sigma_bd = K / sqrt(f) = {_num(da['random_walk_sigma'])} m/s^2",
        f"#   gyroscope white sigma_d = N sqrt(f) = {_num(dg['white_noise_sigma'])} rad/s, "
        f"bias step sigma_bd = K / sqrt(f) = {_num(dg['random_walk_sigma'])} rad/s",
    ]
    for sensor in result.sensors():
        if sensor.combined.random_walk is None:
            notes = [r.random_walk_note for r in sensor.axes if r.random_walk_note]
            lines.append(f"# {sensor.sensor} random walk NOT identified: {notes[0] if notes else 'no +1/2 region'}")
    if result.accel.topic is None and not rostopic:
        lines.append("# the input had no topic: set rostopic to your IMU topic (or run with --rostopic).")
    if result.united_topic is None and result.accel.topic is not None and not rostopic:
        lines.append("# accel and gyro came from separate topics: Kalibr needs one united sensor_msgs/Imu topic.")
    lines += [
        f"accelerometer_noise_density: {_num(v['accelerometer_noise_density'])}  # m/s^2/sqrt(Hz)",
        f"accelerometer_random_walk: {_num(v['accelerometer_random_walk'])}  # m/s^3/sqrt(Hz)",
        f"gyroscope_noise_density: {_num(v['gyroscope_noise_density'])}  # rad/s/sqrt(Hz)",
        f"gyroscope_random_walk: {_num(v['gyroscope_random_walk'])}  # rad/s^2/sqrt(Hz)",
        f'rostopic: "{v["rostopic"]}"',
        f"update_rate: {f:.6g}  # Hz",
        "",
    ]
    return "\n".join(lines)


def write_kalibr_yaml(path: str | os.PathLike[str], result: AllanResult, rostopic: str | None = None) -> None:
    """Write the Kalibr imu.yaml atomically."""
    with atomic_write(path) as fh:
        fh.write(kalibr_yaml_text(result, rostopic))
