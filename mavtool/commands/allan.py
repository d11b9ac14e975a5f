"""``mavtool allan``: IMU noise (white noise density, random walk, bias instability) by Allan variance."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import click

from mavtool.commands.options import InputPath

#: the files ``--out DIR`` writes (imu.yaml only when ``--yaml`` is not given)
OUT_FILES = ("allan_accel.csv", "allan_gyro.csv", "allan_accel.png", "allan_gyro.png")


@click.command("allan")
@click.argument("log", type=InputPath())
@click.option("--accel-topic", help="sensor_msgs/Imu topic of the accelerometer (default: found by role).")
@click.option("--gyro-topic", help="sensor_msgs/Imu topic of the gyroscope (default: found by role).")
@click.option("--imu-topic", help="United sensor_msgs/Imu topic (accel + gyro), e.g. /camera/imu.")
@click.option("--out", "out_dir", type=click.Path(), help="Folder for PNG plots, csv curves and imu.yaml.")
@click.option("--json", "json_path", type=click.Path(), help="Write every number as JSON here.")
@click.option("--yaml", "yaml_path", type=click.Path(), help="Write the Kalibr imu.yaml here (default: OUT/imu.yaml).")
@click.option("--params", "params_path", type=InputPath(dir_okay=False), help="YAML with analysis parameters (options below override it).")
@click.option("--gaps", type=click.Choice(["split", "refuse"]), help="Stamp gaps: pool gap-free segments, or refuse.  [default: split]")
@click.option("--combine", type=click.Choice(["max", "mean"]), help="Kalibr value over the axes: largest or average.  [default: max]")
@click.option("--taus-per-decade", type=int, help="Averaging times per decade, 1 to 100.  [default: 16]")
@click.option("--rostopic", help="rostopic written to imu.yaml (default: the united topic, else the gyro topic).")
@click.option("--progress/--no-progress", "show_progress", default=True, help="Progress bar while reading a log.")
def allan(log: str, accel_topic: str | None, gyro_topic: str | None, imu_topic: str | None, out_dir: str | None,
          json_path: str | None, yaml_path: str | None, params_path: str | None, gaps: str | None,
          combine: str | None, taus_per_decade: int | None, rostopic: str | None, show_progress: bool) -> None:
    """Identify IMU noise from a stationary LOG (ROS 1/2 bag, MCAP) or a csv/npz table
    (t, ax, ay, az, gx, gy, gz) by overlapping Allan deviation (thesis App. A-1).

    White noise density N: -1/2 line read at tau = 1 s; random walk K: +1/2 line read at
    tau = 3 s (null when the log shows no +1/2 region); bias instability B = min ADEV / 0.664.
    Prints the table; writes a Kalibr imu.yaml, JSON, csv curves and PNG plots on request.
    Weak results (gaps pooled, a -1/2 line not found or extrapolated) are warned about on
    stderr and listed under "warnings" in the JSON.
    """
    from mavtool.calib.allan_analysis import AllanParams, allan_from_path
    from mavtool.calib.allan_kalibr import write_kalibr_yaml
    from mavtool.calib.allan_report import result_to_json, summary_tables, write_curve_csv
    from mavtool.commands.messages import echo_warnings, write_document
    from mavtool.io.output import Output, guard_outputs

    if yaml_path is None and out_dir is not None:
        yaml_path = str(Path(out_dir) / "imu.yaml")
    guard_outputs(
        [log, params_path],
        [
            Output("--json", json_path),
            Output("--yaml", yaml_path),
            Output("--out", out_dir, kind="dir", names=OUT_FILES),
        ],
    )
    params = AllanParams.from_yaml(params_path) if params_path else AllanParams()
    given: dict[str, Any] = {"gaps": gaps, "combine": combine, "taus_per_decade": taus_per_decade}
    params = dataclasses.replace(params, **{k: v for k, v in given.items() if v is not None})

    result = allan_from_path(log, accel_topic, gyro_topic, imu_topic, params, show_progress)
    click.echo(summary_tables(result, rostopic))
    echo_warnings(result.warnings)
    if json_path:
        write_document(json_path, result_to_json(result, rostopic))
    if yaml_path:
        write_kalibr_yaml(yaml_path, result, rostopic)
    if out_dir:
        from mavtool.calib.allan_plot import plot_sensor

        out = Path(out_dir)
        for s in result.sensors():
            write_curve_csv(out / f"allan_{s.sensor}.csv", s)
            plot_sensor(out / f"allan_{s.sensor}.png", s)
    written = [p for p in (json_path, yaml_path) if p]
    if out_dir:
        written.append(f"{out_dir}/allan_{{accel,gyro}}.{{png,csv}}")
    if written:
        click.echo("\nwritten: " + ", ".join(written), err=True)
