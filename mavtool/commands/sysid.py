"""``mavtool sysid``: identify the Bebop 2 model parameters (Table A-3) from commands and mocap."""

from __future__ import annotations

from pathlib import Path

import click

from mavtool.commands.options import InputPath

#: the files ``--out DIR`` writes
OUT_FILES = ("model_params.yaml", "sysid_validation.png")


@click.command("sysid")
@click.argument("log", type=InputPath(path_type=Path))
@click.option("--cmd-topic", help="Velocity commands (geometry_msgs Twist / TwistStamped, bebop_autonomy convention).")
@click.option("--body", help="Mocap pose topic of the MAV body.")
@click.option("--config", type=InputPath(dir_okay=False), help="YAML with identification settings (u_max, ...).")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), help="Folder for plots and model_params.yaml.")
@click.option("--json", "json_path", type=click.Path(path_type=Path), help="Write the results as JSON here.")
@click.option("--params-yaml", type=click.Path(path_type=Path), help="Write the model as planner parameters (YAML, section model).")
def sysid(log: Path, cmd_topic: str | None, body: str | None, config: str | None, out_dir: Path | None,
          json_path: Path | None, params_yaml: Path | None) -> None:
    """Fit K_vz, K_phi, K_theta, tau_vz, tau_phi, tau_theta, A_x, A_y of the Bebop 2 model
    (App. A-4) from LOG, with 95 % confidence intervals and validation on the held-out end.
    Weak results (a loop barely excited, a time constant at its fit bound) are warned about on
    stderr and listed under "warnings" in the JSON."""
    from mavtool.calib.sysid import SysidParams, identify, write_model_yaml
    from mavtool.calib.sysid_read import read_sysid_inputs
    from mavtool.commands.messages import echo_warnings, write_document
    from mavtool.io.output import Output, guard_outputs
    from mavtool.table import render_table
    from mavtool.vehicle.params import TABLE_A3, BebopParams

    guard_outputs(
        [log, config],
        [Output("--json", json_path), Output("--params-yaml", params_yaml), Output("--out", out_dir, kind="dir", names=OUT_FILES)],
    )
    params = SysidParams.from_yaml(config) if config else SysidParams()
    inp, cmd_t, body_t = read_sysid_inputs(log, cmd_topic, body, params.u_max)
    res = identify(inp, params, str(log), body_t)
    ref = BebopParams().table_a3()

    rows = [
        ["Value", *[res.params[k] for k in TABLE_A3]],
        ["95% CI +-", *[res.ci95[k] for k in TABLE_A3]],
        ["Table A-3", *[ref[k] for k in TABLE_A3]],
    ]
    click.echo(render_table(["Parameters", *TABLE_A3], rows, title=f"{log}: identified Bebop 2 model ({cmd_t}, {body_t})"))
    vrows = [[k, v["r2"], v["rmse"]] for k, v in res.validation.items()]
    click.echo(render_table(["validation", "R^2", "RMSE"], vrows, title=f"held-out {res.n_val} samples (rad, m/s)"))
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
