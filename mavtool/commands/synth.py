"""``mavtool synth``: write a synthetic D435i + IMU + OptiTrack log with exact ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from mavtool.sim.scenarios import SCENARIOS

if TYPE_CHECKING:
    from mavtool.sim.depth_sensor import DepthNoise
    from mavtool.sim.scene import Scene

#: scenarios with a generator of their own (module, function, default duration s): the
#: calibration board flight of App. A-3 and the excitation flight of App. A-4
SPECIAL_SCENARIOS = {
    "calib-mocap": ("mavtool.sim.calib_log", "write_calib_mocap_log", 40.0),
    "sysid": ("mavtool.sim.sysid_log", "write_sysid_log", 120.0),
}


@click.command("synth")
@click.argument("scenario", type=click.Choice(sorted([*SCENARIOS, *SPECIAL_SCENARIOS])))
@click.option("--out", "out", required=True, type=click.Path(dir_okay=True, path_type=Path), help="Log to write.")
@click.option("--format", "fmt", type=click.Choice(["mcap", "ros1", "ros2"]), default="mcap", show_default=True)
@click.option("--duration", type=click.FloatRange(min=0.0, min_open=True), default=None, help="Seconds (default: the scenario's).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--imu", "imu_mode", type=click.Choice(["separate", "united"]), default="separate", show_default=True)
@click.option("--depth-rate", type=click.FloatRange(min=0.0, min_open=True, max=90.0), default=None, help="Depth frame rate, Hz (default 60).")
@click.option("--compression", type=click.Choice(["zstd", "lz4", "none"]), default=None, help="Chunk compression (default: zstd; lz4 for ros1).")
@click.option(
    "--config",
    "config_path",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="YAML with sensor parameters (sections imu, accel_clock, gyro_clock, mocap, camera, depth_noise).",
)
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Write a JSON summary.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def synth(
    scenario: str,
    out: Path,
    fmt: str,
    duration: float | None,
    seed: int,
    imu_mode: str,
    depth_rate: float | None,
    compression: str | None,
    config_path: Path | None,
    json_path: Path | None,
    quiet: bool,
) -> None:
    """Generate SCENARIO into the log OUT (and OUT.truth.json with the static truth).

    Scenarios: vio-lab (60 s room flight), static-obstacles, pedestrians, imu-static (4 h IMU),
    calib-mocap (camera views a landmark board, App. A-3), sysid (excitation commands flown
    through the Bebop 2 model, App. A-4).
    """
    if scenario in SPECIAL_SCENARIOS:
        if imu_mode != "separate" or depth_rate is not None or compression is not None or config_path is not None:
            raise click.UsageError(f"{scenario}: --imu, --depth-rate, --compression and --config do not apply")
        _special(scenario, out, fmt, duration, seed, json_path, quiet)
        return
    from mavtool.io.output import write_json
    from mavtool.sim.depth_sensor import DepthNoise
    from mavtool.sim.generate import SynthOptions, synthesize
    from mavtool.sim.scenarios import get_scenario
    from mavtool.table import render_table

    scene = get_scenario(scenario)
    depth_noise = DepthNoise()
    if config_path is not None:
        scene, depth_noise = _apply_config(scene, config_path)

    if fmt == "ros1" and compression == "zstd":
        raise click.BadParameter("ROS 1 bags support lz4 or none", param_hint="--compression")
    opts = SynthOptions(
        fmt=fmt,  # type: ignore[arg-type]
        duration_s=duration,
        seed=seed,
        imu_mode=imu_mode,  # type: ignore[arg-type]
        depth_rate_hz=depth_rate,
        compression=compression,  # type: ignore[arg-type]
        depth_noise=depth_noise,
        show_progress=not quiet,
    )
    from mavtool.io.writer import check_output_path

    try:
        check_output_path(out, opts.fmt)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--out") from None
    summary = synthesize(scene, out, opts)
    rows = [[name, mtype, count] for name, (mtype, count) in summary.topics.items()]
    click.echo(render_table(["topic", "type", "messages"], rows, title=f"{summary.path} ({summary.fmt})"))
    click.echo(
        render_table(
            ["scenario", "seed", "log s", "wall s", "real-time factor", "MB"],
            [[summary.scenario, summary.seed, summary.duration_s, summary.wall_s, summary.realtime_factor, summary.size_bytes / 1e6]],
        )
    )
    click.echo(f"truth: {summary.truth_path}")
    if json_path is not None:
        write_json(json_path, summary.to_dict())


def _special(scenario: str, out: Path, fmt: str, duration: float | None, seed: int, json_path: Path | None, quiet: bool) -> None:
    """Run one of :data:`SPECIAL_SCENARIOS` and print what it wrote."""
    import importlib
    import time

    from mavtool.io.log import open_log
    from mavtool.io.output import write_json
    from mavtool.io.writer import check_output_path
    from mavtool.table import render_table

    module, func, default_s = SPECIAL_SCENARIOS[scenario]
    try:
        check_output_path(out, fmt)  # type: ignore[arg-type]
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--out") from None
    write = getattr(importlib.import_module(module), func)
    duration_s = duration if duration is not None else default_s
    t0 = time.perf_counter()
    if not quiet:
        click.echo(f"writing {scenario} ({duration_s:g} s) to {out} ...", err=True)
    write(out, fmt, seed, duration_s)
    wall = time.perf_counter() - t0
    with open_log(out) as log:
        topics = {name: (info.msgtype, info.count) for name, info in log.topics.items()}
    click.echo(render_table(["topic", "type", "messages"], [[n, t, c] for n, (t, c) in topics.items()], title=f"{out} ({fmt})"))
    click.echo(render_table(["scenario", "seed", "log s", "wall s", "real-time factor"], [[scenario, seed, duration_s, wall, duration_s / wall]]))
    truth = Path(f"{out}.truth.json")
    click.echo(f"truth: {truth}")
    if json_path is not None:
        write_json(json_path, {
            "path": str(out), "truth_path": str(truth), "scenario": scenario, "format": fmt, "seed": seed,
            "duration_s": duration_s, "wall_s": wall, "realtime_factor": duration_s / wall,
            "size_bytes": sum(f.stat().st_size for f in ([out] if out.is_file() else out.rglob("*"))),
            "topics": {n: {"type": t, "count": c} for n, (t, c) in topics.items()},
        })


def _apply_config(scene: Scene, path: Path) -> tuple[Scene, DepthNoise]:
    """The scene with its rig parameters from the YAML file, and the depth noise model."""
    import yaml

    from mavtool.errors import BadInput
    from mavtool.sim.depth_sensor import DepthNoise
    from mavtool.sim.scene import rig_with_overrides

    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise BadInput(path, f"not valid YAML: {str(exc).splitlines()[0]}") from None
    if not isinstance(doc, dict):
        raise BadInput(path, "the config must be a YAML mapping of sections")
    try:
        rig = rig_with_overrides(scene.rig, doc)
        depth = DepthNoise.from_mapping(dict(doc.get("depth_noise") or {}))
    except (ValueError, TypeError) as exc:
        raise BadInput(path, str(exc)) from None
    return scene.with_(rig=rig), depth
