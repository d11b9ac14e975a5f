"""``mavtool info LOG``: the topics of a log with type, count, rate, span and role."""

from __future__ import annotations

import click

from mavtool.commands.messages import write_document
from mavtool.commands.options import InputPath


@click.command("info")
@click.argument("log", type=InputPath(path_type=str))
@click.option("--json", "json_path", type=click.Path(path_type=str), help="Write the summary as JSON here.")
def info(log: str, json_path: str | None) -> None:
    """Topics of LOG (ROS 1 bag, ROS 2 bag folder / .db3 / .mcap, or MCAP file).

    Prints kind, start, end and duration, and per topic its type, message count, rate,
    time span and the role mavtool recognised (stereo images, depth, IMU, mocap pose,
    odometry, cmd_vel, TF). Counts and times come from the log's index. ``--json`` may not
    name the log itself, a file inside a log folder or the log's sidecar.
    """
    from mavtool.io.log_info import log_summary, render_summary
    from mavtool.io.output import Output, guard_outputs

    guard_outputs([log], [Output("--json", json_path)])
    summary = log_summary(log)
    if json_path:
        write_document(json_path, summary)
    click.echo(render_summary(summary))
