"""``mavtool detect``: U-depth obstacle detection and Kalman tracking over a log (thesis Ch. 5)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import click

from mavtool.commands.messages import echo_warnings, write_document
from mavtool.errors import BadInput

if TYPE_CHECKING:
    from mavtool.perception.run import DetectionRun

#: the plots ``--out`` writes besides ``facades_<id>.png`` per true obstacle
PLOT_NAMES = ("topview.png", "runtime.png")


def print_tables(run: DetectionRun) -> None:
    from mavtool.table import render_table

    n = len(run.frames)
    dets = sum(len(f.cubes) for f in run.frames)
    rows: list[list[object]] = [
        ["frames", n],
        ["frames without valid depth", sum(f.empty for f in run.frames)],
        ["frames without pose", sum(f.no_pose for f in run.frames)],
        ["detections per frame", dets / n if n else None],
        ["tracks reported per frame", sum(len(f.tracks) for f in run.frames) / n if n else None],
    ]
    click.echo(render_table(["", "value"], rows, title=f"mavtool detect: {run.log} ({run.depth_topic})"))
    click.echo(f"camera: {run.camera_source}; pose: {run.pose_source}; truth: {run.truth_source or 'none'}")
    if run.has_truth and run.facades is not None:
        frows: list[list[object]] = []
        for oid, s in run.facades.summary().items():
            for name, v in s.items():
                frows.append([oid, name, v["mean"], v["std"], v["mean_abs"], int(v["frames"])])
        click.echo()
        click.echo(render_table(["obstacle", "facade", "mean m", "std m", "mean |e| m", "frames"], frows,
                                title="facade errors (detected - true, Fig. 5-7)"))
    if run.has_truth and run.tracking is not None:
        trows: list[list[object]] = [
            [oid, s["position_error"], s["velocity_error"], s["frames"], s["position_error_seen"],
             s["velocity_error_seen"], s["frames_seen"], s["tracked_fraction"], s["misses"], s["id_switches"],
             " ".join(map(str, cast("list[int]", s["track_ids"])))]
            for oid, s in run.tracking.summary().items()
        ]
        click.echo()
        click.echo(render_table(["obstacle", "avg position error m", "avg velocity error m/s", "frames",
                                 "seen: pos m", "seen: vel m/s", "seen frames", "tracked", "misses", "id switches",
                                 "track ids"], trows,
                                title="tracking errors (Table 5-1; 'seen' = track updated by a detection that frame)"))
    rt = run.runtime_ms()
    rrows: list[list[object]] = [
        [name, st.get("mean"), st.get("median"), st.get("p75"), st.get("p95"), st.get("max")] for name, st in rt.items()
    ]
    click.echo()
    click.echo(render_table(["step", "mean ms", "median ms", "p75 ms", "p95 ms", "max ms"], rrows, title="runtime per frame"))


def gate_value(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
    """A gate on an error is a number >= 0 (inf: no gate); NaN or a negative one would fail every run."""
    from mavtool.errors import ParamError

    if value is not None and not value >= 0:
        raise ParamError(str(param.name), value, "must be a number >= 0 (a bound on a mean error)")
    return value



@click.command("detect")
@click.option("--bag", "log_path", required=True, type=click.Path(path_type=Path),
              help="Log: ROS 1 bag, ROS 2 bag or MCAP.")
@click.option("--depth-topic", default=None, help="Depth image topic (default: found by role).")
@click.option("--pose", default=None, metavar="SPEC",
              help="Camera pose source: mocap:TOPIC (needs T_M_C), LOG:TOPIC or a trajectory file "
                   "(default: /truth/camera_pose, else the MAV's mocap topic).")
@click.option("--camera-in-marker", default=None, type=click.Path(),
              help="YAML/JSON with the 4x4 camera pose in the pose source's frame (T_M_C; default: truth metadata).")
@click.option("--config", "config", default=None, type=click.Path(),
              help="YAML parameters {detect: {...}, track: {...}}.")
@click.option("--set", "overrides", multiple=True, metavar="SECTION.NAME=VALUE",
              help="Override one parameter, e.g. --set detect.t_h=0.4 (repeatable).")
@click.option("--out", "out_dir", default=None, type=click.Path(path_type=Path),
              help="Folder for the PNG plots (facades, top view, runtime).")
@click.option("--json", "json_path", default=None, type=click.Path(path_type=Path),
              help="Write all frames, the evaluation and the runtimes as JSON.")
@click.option("--mcap-out", default=None, type=click.Path(path_type=Path),
              help="Write detections and tracks as MarkerArray beside the depth image (Foxglove).")
@click.option("--truth", "truth", type=click.Choice(["auto", "markers", "mocap", "none"]), default="auto",
              show_default=True, help="Obstacle ground truth: /truth/obstacles markers, mocap bodies, or none.")
@click.option("--obstacle-sizes", default=None, type=click.Path(),
              help="YAML {mocap topic or body name: [l, w, h]} for mocap ground truth.")
@click.option("--max-facade-error", type=float, default=None, callback=gate_value,
              help="Gate: mean |error| of front/left/right/top, m.")
@click.option("--max-position-error", type=float, default=None, callback=gate_value,
              help="Gate: average track position error, m.")
@click.option("--max-velocity-error", type=float, default=None, callback=gate_value,
              help="Gate: average track velocity error, m/s.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def detect(
    log_path: Path,
    depth_topic: str | None,
    pose: str | None,
    camera_in_marker: str | None,
    config: str | None,
    overrides: tuple[str, ...],
    out_dir: Path | None,
    json_path: Path | None,
    mcap_out: Path | None,
    truth: str,
    obstacle_sizes: str | None,
    max_facade_error: float | None,
    max_position_error: float | None,
    max_velocity_error: float | None,
    quiet: bool,
) -> None:
    """Detect obstacles as cubes in the depth images of LOG (U-depth map), track them with a
    Kalman filter, and evaluate against obstacle ground truth when the log has it."""
    from mavtool.io.output import Output, guard_outputs, make_dirs
    from mavtool.params import params_from_yaml, with_overrides
    from mavtool.perception.detection_gates import check_gates
    from mavtool.perception.params import ObstacleParams
    from mavtool.perception.run import run_detection
    from mavtool.progress import progress

    guard_outputs(
        [log_path, config, camera_in_marker, obstacle_sizes, pose_input(pose)],
        [Output("--json", json_path), Output("--out", out_dir, kind="dir", names=PLOT_NAMES),
         Output("--mcap-out", mcap_out, kind="log")],
    )
    for option, given in (("--config", config), ("--camera-in-marker", camera_in_marker),
                          ("--obstacle-sizes", obstacle_sizes)):
        if given is not None and not Path(given).is_file():  # also when the run would not read it
            raise BadInput(given, f"{option}: " + ("is a folder, a file is needed here" if Path(given).is_dir()
                                                   else "no such file"))
    if mcap_out is not None and mcap_out.is_dir():
        raise BadInput(mcap_out, "--mcap-out: is a folder, an MCAP file name is needed here")
    params = params_from_yaml(ObstacleParams, config) if config else ObstacleParams()
    params = with_overrides(params, overrides, source="--set")

    writer = None
    if mcap_out is not None:
        from mavtool.io.detection_log import MarkerLog

        writer = MarkerLog(mcap_out)

    from mavtool.perception.marker_log import marked

    def on_frame(frame: Any, img: Any) -> None:
        if writer is not None:
            writer.add(frame.stamp_ns, img, frame.T_W_C, *marked(frame.cubes, frame.tracks))

    def bar(items: Any, n: int) -> Any:
        return progress(items, length=n, label="detect", enabled=not quiet)

    try:
        run = run_detection(log_path, params, depth_topic, pose, camera_in_marker, progress=bar, on_frame=on_frame,
                            truth=truth, obstacle_sizes=obstacle_sizes)
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    echo_warnings(run.warnings)
    if writer is not None:
        writer.close()
    if json_path is not None:
        write_document(json_path, run.to_dict())
    if out_dir is not None:
        from mavtool.perception.plots import plot_facades, plot_runtime, plot_topview

        make_dirs(out_dir)
        plot_facades(run, out_dir)
        plot_topview(run, out_dir)
        plot_runtime(run, out_dir)
    print_tables(run)
    check_gates(run, max_facade_error, max_position_error, max_velocity_error)


def pose_input(pose: str | None) -> str | None:
    """The file ``--pose`` reads: a trajectory file, or the log of LOG:TOPIC (None for mocap:TOPIC,
    a topic of the ``--bag`` log, or a file that does not exist)."""
    if pose is None or pose.startswith("mocap:"):
        return None
    if Path(pose).exists():
        return pose
    from mavtool.io.poses import parse_log_spec

    spec = parse_log_spec(pose)
    return str(spec[0]) if spec is not None else None
