"""``mavtool synth``: write a synthetic D435i + IMU + OptiTrack log with exact ground truth.

Before anything is generated: the flags are checked (``--duration``, ``--seed``,
``--depth-rate`` as :class:`~mavtool.sim.generate.SynthOptions`), the outputs (``--out`` with
its ``.truth.json`` sidecar, ``--json``) against the inputs (``--config``) and for being
writable, the config's sections as parameter classes, and the memory and disk space the log
needs against the machine (:mod:`mavtool.sim.log_budget`). The log, its sidecar and the JSON
summary appear together when the command finishes, or not at all.
"""

from __future__ import annotations

import errno
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from mavtool.commands.messages import write_document
from mavtool.sim.scenarios import SCENARIOS

if TYPE_CHECKING:
    from mavtool.sim.generate import SynthOptions

#: scenarios with a generator of their own (module, function, default duration s): the
#: calibration board flight of App. A-3 and the excitation flight of App. A-4
SPECIAL_SCENARIOS = {
    "calib-mocap": ("mavtool.sim.calib_log", "generate_calib_mocap_log", 40.0),
    "sysid": ("mavtool.sim.sysid_log", "generate_sysid_log", 120.0),
}

#: SynthOptions field -> the option that sets it
OPTION_OF = {"duration_s": "--duration", "seed": "--seed", "depth_rate_hz": "--depth-rate", "compression": "--compression"}


@click.command("synth")
@click.argument("scenario", type=click.Choice(sorted([*SCENARIOS, *SPECIAL_SCENARIOS])))
@click.option("--out", "out", required=True, type=click.Path(dir_okay=True, path_type=Path), help="Log to write.")
@click.option("--format", "fmt", type=click.Choice(["mcap", "ros1", "ros2"]), default="mcap", show_default=True)
@click.option("--duration", type=float, default=None, help="Seconds, > 0 (default: the scenario's).")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed, 0 <= seed < 2^32.")
@click.option("--imu", "imu_mode", type=click.Choice(["separate", "united"]), default="separate", show_default=True)
@click.option("--depth-rate", type=float, default=None, help="Depth frame rate, Hz, in (0, 90] (default 60).")
@click.option("--compression", type=click.Choice(["zstd", "lz4", "none"]), default=None, help="Chunk compression (default: zstd; lz4 for ros1).")
@click.option(
    "--config",
    "config_path",
    type=click.Path(path_type=Path),
    default=None,
    help="YAML with sensor parameters (sections imu, accel_clock, gyro_clock, mocap, camera, depth_noise).",
)
@click.option("--emitter", type=click.Choice(["on", "off"]), default="off", show_default=True,
              help="The D435's dot projector: its pattern in both infrared images (recorded in the truth).")
@click.option("--depth-model", type=click.Choice(["ideal", "d435i"]), default=None,
              help="Depth model: d435i (default; correlated and temporal matcher noise, flying pixels, holes, "
                   "subpixel steps) or ideal (i.i.d. noise); overrides the config's depth_noise.model. "
                   "Recorded in the truth.")
@click.option("--channel", type=click.Choice(["all", "vz", "phi", "theta", "wz"]), default="all", show_default=True,
              help="sysid only: all (every channel excited over --duration) or one channel with the structure of real "
                   "identification flights: +-1 bang-bang on that cmd_vel field at 15 Hz for --excite-s, then the "
                   "command stream stops and the vehicle hovers --hover-s with active braking.")
@click.option("--excite-s", type=click.FloatRange(0.1, 600), default=None,
              help="sysid, one channel: seconds of bang-bang commands, at least 0.1 (default 10).")
@click.option("--hover-s", type=click.FloatRange(0, 600), default=None,
              help="sysid, one channel: seconds of hover after the command stream stops (default 3).")
@click.option("--delay-ms", type=click.FloatRange(0, 1000), default=None,
              help="sysid: command latency of every channel, ms (default 0 with --channel all, 60 with one channel).")
@click.option("--max-tilt-deg", type=click.FloatRange(0, 35, min_open=True), default=None,
              help="sysid: bebop_autonomy's max tilt, deg: linear.x/y = 1 means this roll/pitch (default 12).")
@click.option("--max-vz", type=click.FloatRange(0, 6, min_open=True), default=None,
              help="sysid: the driver's max vertical speed, m/s: linear.z = 1 means this (default 1).")
@click.option("--max-yaw-rate-deg", type=click.FloatRange(0, 360, min_open=True), default=None,
              help="sysid: the driver's max yaw rate, deg/s: angular.z = 1 means this (default 90).")
@click.option("--json", "json_path", type=click.Path(path_type=Path), default=None, help="Write a JSON summary.")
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
    emitter: str,
    depth_model: str | None,
    channel: str,
    excite_s: float | None,
    hover_s: float | None,
    delay_ms: float | None,
    max_tilt_deg: float | None,
    max_vz: float | None,
    max_yaw_rate_deg: float | None,
    json_path: Path | None,
    quiet: bool,
) -> None:
    """Generate SCENARIO into the log OUT (and OUT.truth.json with the static truth).

    Scenarios: vio-lab (60 s room flight), static-obstacles, pedestrians, imu-static (4 h IMU),
    calib-mocap (camera views a landmark board, App. A-3), sysid (excitation commands flown
    through the Bebop 2 model, App. A-4; --channel vz|phi|theta|wz writes one channel's flight as
    real ones are: bang-bang, the stream stopping, hover with braking, latency, the pose on
    /bebop/pose at 120 Hz; a train and a test log are two seeds).
    """
    from mavtool.errors import UsageError

    sysid_flags = {"--channel": channel != "all", "--excite-s": excite_s is not None, "--hover-s": hover_s is not None,
                   "--delay-ms": delay_ms is not None, "--max-tilt-deg": max_tilt_deg is not None,
                   "--max-vz": max_vz is not None, "--max-yaw-rate-deg": max_yaw_rate_deg is not None}
    given = [k for k, v in sysid_flags.items() if v]
    if scenario != "sysid" and given:
        raise UsageError(f"synth {scenario}: {', '.join(given)} {'applies' if len(given) == 1 else 'apply'} to synth sysid only")
    if channel == "all" and (excite_s is not None or hover_s is not None):
        raise UsageError("synth sysid --channel all: --excite-s and --hover-s apply to one channel (the flight lasts --duration)")
    if channel != "all" and duration is not None:
        raise UsageError(f"synth sysid --channel {channel}: --duration does not apply (the flight lasts --excite-s + --hover-s)")

    special = scenario in SPECIAL_SCENARIOS
    if special and (imu_mode != "separate" or depth_rate is not None or compression is not None or config_path is not None
                    or emitter != "off" or depth_model is not None):
        raise UsageError(
            f"synth {scenario}: --imu, --depth-rate, --compression, --config, --emitter and --depth-model do not apply"
        )
    opts = _options(fmt, duration, seed, imu_mode, depth_rate, compression, quiet)
    _guard(out, fmt, config_path, json_path)
    if special:
        structure: dict[str, Any] = {}
        if scenario == "sysid":
            structure = _sysid_structure(channel, excite_s, hover_s, delay_ms, max_tilt_deg, max_vz, max_yaw_rate_deg)
        _special(scenario, out, opts, json_path, structure)
        return
    from mavtool.sim.generate import synthesize
    from mavtool.sim.log_budget import check_need, scene_need
    from mavtool.sim.scenarios import get_scenario
    from mavtool.sim.scene import scene_with_config
    from mavtool.table import render_table

    scene = get_scenario(scenario)
    if config_path is not None:
        scene, depth_noise = scene_with_config(scene, config_path)
        opts = _replace_options(opts, depth_noise=depth_noise)
    opts = _replace_options(opts, emitter=emitter == "on")
    if depth_model is not None:
        from dataclasses import replace

        opts = _replace_options(opts, depth_noise=replace(opts.depth_noise, model=depth_model))  # type: ignore[arg-type]
    need, duration_s = scene_need(scene, opts)
    check_need(need, duration_s, out, option="--duration")
    with _disk_full(out):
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
        write_document(json_path, summary.to_dict())


@contextmanager
def _disk_full(out: Path) -> Iterator[None]:
    """A full disk (or quota, or file size limit) while writing is bad input for ``--out`` (exit 3), not a bug."""
    from mavtool.errors import BadInput

    try:
        yield
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            raise BadInput(out, f"--out: cannot write the log ({exc.strerror or exc})") from exc
        raise


def _options(
    fmt: str, duration: float | None, seed: int, imu_mode: str, depth_rate: float | None, compression: str | None, quiet: bool
) -> SynthOptions:
    """The flags as SynthOptions; a bad value is a ParamError naming its option."""
    from mavtool.errors import ParamError
    from mavtool.sim.generate import SynthOptions

    try:
        return SynthOptions(
            fmt=fmt,  # type: ignore[arg-type]
            duration_s=duration,
            seed=seed,
            imu_mode=imu_mode,  # type: ignore[arg-type]
            depth_rate_hz=depth_rate,
            compression=compression,  # type: ignore[arg-type]
            show_progress=not quiet,
        )
    except ParamError as exc:
        raise ParamError(OPTION_OF.get(exc.key, exc.key), exc.value, exc.allowed) from None


def _replace_options(opts: SynthOptions, **changes: Any) -> SynthOptions:
    from dataclasses import replace

    return replace(opts, **changes)


def _guard(out: Path, fmt: str, config_path: Path | None, json_path: Path | None) -> None:
    """Outputs against inputs and writable (exit 2 / 3), and ``--out`` a log of this kind (exit 2)."""
    from mavtool.errors import UsageError
    from mavtool.io.output import Output, guard_outputs
    from mavtool.io.truth import SIDECAR_SUFFIX
    from mavtool.io.writer import check_output_path

    guard_outputs(
        [config_path],
        [Output("--out", out, kind="log", sidecars=(SIDECAR_SUFFIX,), folder=fmt == "ros2"), Output("--json", json_path)],
    )
    try:
        check_output_path(out, fmt)  # type: ignore[arg-type]
    except ValueError as exc:
        raise UsageError(f"--out {out}: {exc}") from None


def _sysid_structure(channel: str, excite_s: float | None, hover_s: float | None, delay_ms: float | None,
                     max_tilt_deg: float | None, max_vz: float | None, max_yaw_rate_deg: float | None) -> dict[str, Any]:
    """The keyword arguments of :func:`mavtool.sim.sysid_log.generate_sysid_log` from the sysid flags."""
    from dataclasses import replace

    from mavtool.vehicle.params import BEBOP_LIMITS, BebopParams

    limits = replace(BEBOP_LIMITS, **{k: v for k, v in (("max_tilt_deg", max_tilt_deg), ("max_vz", max_vz),
                                                          ("max_yaw_rate_deg", max_yaw_rate_deg)) if v is not None})
    delay = (0.0 if channel == "all" else 60.0) if delay_ms is None else delay_ms
    d = delay / 1e3
    model = BebopParams(delay_vz=d, delay_phi=d, delay_theta=d, delay_wz=d)
    out: dict[str, Any] = {"channel": channel, "limits": limits, "model": model}
    if channel != "all":
        out.update(excite_s=10.0 if excite_s is None else excite_s, hover_s=3.0 if hover_s is None else hover_s)
    return out


def _special(scenario: str, out: Path, opts: SynthOptions, json_path: Path | None, structure: dict[str, Any]) -> None:
    """Run one of :data:`SPECIAL_SCENARIOS` (``structure``: the sysid flight's keyword arguments)
    and print what it wrote."""
    import importlib
    import time

    from mavtool.io.truth import sidecar_path
    from mavtool.sim.generate import SynthSummary
    from mavtool.sim.log_budget import calib_need, check_need, sysid_need
    from mavtool.table import render_table

    module, func, default_s = SPECIAL_SCENARIOS[scenario]
    duration_s = opts.duration_s if opts.duration_s is not None else default_s
    mod = importlib.import_module(module)
    kwargs: dict[str, Any] = {}
    if scenario == "calib-mocap":
        from mavtool.sim.mocap_model import MocapParams

        p = mod.CalibLogParams()
        need = calib_need(duration_s, p.image_rate_hz, p.depth_every, MocapParams().rate_hz)
        kwargs["show_progress"] = opts.show_progress
        option = "--duration"
    elif structure.get("channel", "all") == "all":
        p = mod.SysidLogParams()
        need = sysid_need(duration_s, p.cmd_rate_hz, p.sim_rate_hz, p.mocap_rate_hz)
        kwargs.update(structure)
        option = "--duration"
    else:
        from mavtool.sim.sysid_channel import ChannelLogParams

        cp = ChannelLogParams()
        duration_s = structure["excite_s"] + structure["hover_s"]
        need = sysid_need(duration_s, cp.cmd_rate_hz, cp.sim_rate_hz, cp.mocap_rate_hz)
        kwargs.update(structure)
        option = "--excite-s"
    check_need(need, duration_s, out, option=option)
    t0 = time.perf_counter()
    if opts.show_progress:
        click.echo(f"writing {scenario} ({duration_s:g} s) to {out} ...", err=True)
    with _disk_full(out):
        _, log = getattr(mod, func)(out, opts.fmt, opts.seed, duration_s, **kwargs)
    wall = time.perf_counter() - t0
    summary = SynthSummary(str(out), str(sidecar_path(out)), scenario, opts.fmt, opts.seed, duration_s, wall, dict(log.topics), log.size_bytes)
    rows = [[n, t, c] for n, (t, c) in summary.topics.items()]
    click.echo(render_table(["topic", "type", "messages"], rows, title=f"{out} ({opts.fmt})"))
    click.echo(render_table(["scenario", "seed", "log s", "wall s", "real-time factor"], [[scenario, opts.seed, duration_s, wall, summary.realtime_factor]]))
    click.echo(f"truth: {summary.truth_path}")
    if json_path is not None:
        write_document(json_path, summary.to_dict())
