"""``mavtool sysid``: identify the Bebop 2 model parameters (Table A-3, input delays, yaw-rate loop)
from commands and mocap of one or more logs."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import click

from mavtool.commands.options import InputPath

#: the files ``--out DIR`` writes
OUT_FILES = ("model_params.yaml", "sysid_validation.png")


@click.command("sysid")
@click.argument("logs", metavar="LOG [LOG ...]", nargs=-1, required=True, type=InputPath(path_type=Path))
@click.option("--validate", "validate_logs", multiple=True, type=InputPath(path_type=Path),
              help="A log to validate on (repeatable), e.g. the test flight of each channel; default: the held-out "
                   "end of the commanded time of each LOG.")
@click.option("--cmd-topic", help="Velocity commands (geometry_msgs Twist / TwistStamped, bebop_autonomy convention).")
@click.option("--body", help="Mocap pose topic of the MAV body.")
@click.option("--max-tilt-deg", type=click.FloatRange(0.0, 35.0, min_open=True),
              help="bebop_autonomy's max tilt (PilotingSettingsMaxTiltCurrent): linear.x = 1 or linear.y = 1 commands "
                   "this pitch / roll (deg, (0, 35]; default 12, the planner's limit).")
@click.option("--max-vz", type=click.FloatRange(0.0, 6.0, min_open=True),
              help="bebop_autonomy's max vertical speed (SpeedSettingsMaxVerticalSpeedCurrent): linear.z = 1 commands "
                   "this climb rate (m/s, (0, 6]; default 1).")
@click.option("--max-yaw-rate-deg", type=click.FloatRange(0.0, 360.0, min_open=True),
              help="bebop_autonomy's max rotation speed (SpeedSettingsMaxRotationSpeedCurrent): angular.z = 1 commands "
                   "this yaw rate (deg/s, (0, 360]; default 90).")
@click.option("--config", type=InputPath(dir_okay=False), help="YAML with identification settings (u_max, cmd_timeout_s, ...).")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), help="Folder for plots and model_params.yaml.")
@click.option("--json", "json_path", type=click.Path(path_type=Path), help="Write the results as JSON here.")
@click.option("--params-yaml", type=click.Path(path_type=Path),
              help="Write the identified model as planner parameters (YAML, section model; only identified values).")
def sysid(logs: tuple[Path, ...], validate_logs: tuple[Path, ...], cmd_topic: str | None, body: str | None,
          max_tilt_deg: float | None, max_vz: float | None, max_yaw_rate_deg: float | None, config: str | None,
          out_dir: Path | None, json_path: Path | None, params_yaml: Path | None) -> None:
    """Fit the Bebop 2 model (App. A-4) from the LOGs: per channel (vz, phi, theta, yaw rate wz) the
    first-order loop K, tau and its input delay, jointly from every LOG whose commands on that
    channel vary, over the commanded spans (a command holds until the next one or until
    cmd_timeout_s, 0.2 s, bebop_autonomy's cmd_vel_timeout; then the vehicle hovers); drag A_x,
    A_y from the LOGs whose horizontal velocity varies. A channel no LOG excites, or a value the
    data cannot tell from 0, is reported "not identified" with its reason (null in the JSON);
    the command fails (exit 3) only when no channel can be fitted. Validation on the --validate
    logs, else on the held-out end of each LOG's commanded time.

    Command scaling: cmd_vel is normalised; a command of 1 means the driver's max tilt, max
    vertical speed and max rotation speed (--max-tilt-deg, --max-vz, --max-yaw-rate-deg, or
    u_max of --config); give the values the flights were flown with."""
    from mavtool.calib.sysid import LogIn, SysidParams, identify_logs, write_model_yaml
    from mavtool.calib.sysid_read import read_sysid_inputs
    from mavtool.commands.messages import echo_warnings, write_document
    from mavtool.io.output import Output, guard_outputs
    from mavtool.table import render_table

    guard_outputs(
        [*logs, *validate_logs, config],
        [Output("--json", json_path), Output("--params-yaml", params_yaml), Output("--out", out_dir, kind="dir", names=OUT_FILES)],
    )
    params = SysidParams.from_yaml(config) if config else SysidParams()
    u = list(params.u_max)
    if max_tilt_deg is not None:
        u[0] = u[1] = math.radians(max_tilt_deg)
    if max_vz is not None:
        u[2] = max_vz
    if max_yaw_rate_deg is not None:
        u[3] = math.radians(max_yaw_rate_deg)
    params = dataclasses.replace(params, u_max=(u[0], u[1], u[2], u[3]))

    def read(paths: tuple[Path, ...]) -> tuple[list[LogIn], list[str]]:
        items, topics = [], []
        for p in paths:
            inp, cmd_t, body_t = read_sysid_inputs(p, cmd_topic, body, params.u_max)
            items.append(LogIn(inp, str(p), body_t))
            topics.append(f"{cmd_t}, {body_t}")
        return items, topics

    fit_in, topics = read(logs)
    val_in, _ = read(validate_logs)
    res = identify_logs(fit_in, val_in, params)

    from mavtool.calib.sysid import DELAY_NAMES, PARAM_NAMES
    from mavtool.vehicle.params import BebopParams

    ref = BebopParams().table_a3()
    rows = []
    for k in (*PARAM_NAMES, *DELAY_NAMES):
        v = res.params.get(k) if k in res.params else res.delay_s.get(k.removeprefix("delay_"))
        rows.append([k, v if v is not None else "not identified", res.ci95.get(k) if v is not None else None,
                     ref.get(k), res.reasons.get(k, "")])
    sc = res.command_scaling
    names = ", ".join(str(p) for p in logs) if len(logs) <= 3 else f"{len(logs)} logs"
    scale = f"command 1 = {sc['max_tilt_deg']:g} deg tilt, {sc['max_vz']:g} m/s, {sc['max_yaw_rate_deg']:g} deg/s"
    click.echo(render_table(["parameter", "value", "95% CI +-", "Table A-3", "not identified because"], rows,
                            title=f"{names}: identified Bebop 2 model ({topics[0]}; {scale})"))
    vrows = [[k, v["r2"], v["rmse"]] for k, v in res.validation.items()]
    where = "the --validate logs" if validate_logs else "the held-out end of the commanded time"
    click.echo(render_table(["validation", "R^2", "RMSE"], vrows, title=f"{where}: {res.n_val} samples (rad, m/s, rad/s)"))
    echo_warnings(res.warnings)
    if json_path:
        write_document(json_path, res.to_dict())
    if params_yaml:
        write_model_yaml(params_yaml, res)
    if out_dir:
        from mavtool.calib.sysid_plots import plot_sysid

        write_model_yaml(out_dir / "model_params.yaml", res)
        for p in plot_sysid(res, out_dir):
            click.echo(f"plot: {p}", err=True)
