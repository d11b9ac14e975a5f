"""``mavtool vio``: stereo visual-inertial odometry (MSCKF, docs/methods.md §9) over a log.

LOG is a ROS 1 bag, ROS 2 bag or MCAP with the realsense-ros topics (found by role), or a
EuRoC ASL folder. Calibration from the log (camera_info, /tf_static), a Kalibr camchain
(``--calib``, ``--imu-calib``) or the synthetic truth sidecar (``--calib truth``).

Exit codes: 0 done, 1 a gate failed (``--fail-ate`` / ``--fail-rpe`` with ``--eval``), 2 a usage
error (a parameter out of range or unknown, a gate without ``--eval``, an output that would
overwrite an input), 3 bad input (one line naming the file and topic), 4 an internal error.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import click

from mavtool.commands.messages import echo_warnings, say, write_document
from mavtool.commands.options import InputPath
from mavtool.errors import BadInput, UsageError

if TYPE_CHECKING:
    from mavtool.metrics.trajectory_eval import EstimateResult, EvalParams
    from mavtool.odometry.run import InitMethod
    from mavtool.odometry.sources import VioInput
    from mavtool.trajectory import Trajectory
    from mavtool.vio.params import ImuParams, VioParams
    from mavtool.vio.result import VioResult

#: the noise densities an input's IMU calibration (Kalibr imu.yaml, synthetic truth) supplies
IMU_DENSITIES = ("gyro_white", "gyro_walk", "accel_white", "accel_walk")


def resolve_vio_params(config: str | None, overrides: tuple[str, ...], imu_from_input: ImuParams | None) -> VioParams:
    """The VioParams of ``--config`` (sections imu, frontend, filter, triangulation), the input's
    IMU noise densities unless the config has an ``imu`` section, then ``--set`` over both."""
    from mavtool.params import load_yaml, params_from_document, with_overrides
    from mavtool.vio.params import VioParams

    doc = load_yaml(config) if config else None
    params = params_from_document(VioParams, doc, config) if config else VioParams()
    if imu_from_input is not None and not (isinstance(doc, Mapping) and "imu" in doc):
        densities = {k: getattr(imu_from_input, k) for k in IMU_DENSITIES}
        params = dataclasses.replace(params, imu=dataclasses.replace(params.imu, **densities))
    return with_overrides(params, overrides, source="--set")


def evaluate_estimate(gt_spec: str, gt: Trajectory, est: Trajectory, params: EvalParams, log: Path) -> EstimateResult:
    """vio-eval's protocol on the estimate (the IMU frame) of the run over ``log`` against the ground truth."""
    from mavtool.commands.vio_eval import bad_input
    from mavtool.metrics.checks import EvalInputError
    from mavtool.metrics.trajectory_eval import evaluate

    try:
        return evaluate(gt, est, params, "vio", source="mavtool vio")
    except EvalInputError as exc:
        if exc.side == "ref":
            raise bad_input(gt_spec, exc.problem, exc.hint) from exc
        raise BadInput(log, f"the VIO estimate of this log cannot be evaluated: {exc.problem}", hint=exc.hint) from exc


def input_doc(inp: VioInput) -> dict[str, Any]:
    """The ``input`` entry of the JSON: the log, its topics by role, the stereo pairs, the
    calibration's source and time shift (t_imu = t_cam + time_shift, s)."""
    return {
        "path": str(inp.path),
        "topics": dict(inp.topics),
        "stereo_pairs": len(inp.stereo),
        "dropped_unpaired": inp.stereo.dropped_unpaired,
        "calibration": inp.calibration.source,
        "time_shift": inp.calibration.time_shift,
        "imu_noise_from_input": inp.imu_params is not None,
    }


def log_duration(inp: VioInput) -> float | None:
    """The time the stereo pairs of the input span, s (None with fewer than two)."""
    stamps = inp.stereo.stamps
    return float(stamps[-1] - stamps[0]) if len(stamps) > 1 else None


@click.command("vio")
@click.argument("log", type=InputPath(path_type=Path))
@click.option("--config", type=click.Path(), help="YAML with the VIO parameters: sections imu, frontend, filter, triangulation.")
@click.option("--set", "overrides", multiple=True, metavar="SECTION.NAME=VALUE",
              help="Override one parameter, e.g. --set filter.max_clones=15 (repeatable).")
@click.option("--out", type=click.Path(path_type=Path), help="Write the estimate T_W_I (IMU frame) as a TUM trajectory.")
@click.option("--json", "json_path", type=click.Path(path_type=Path), help="Write the run (frames, runtimes, features, parameters, evaluation) as JSON.")
@click.option("--mcap-out", type=click.Path(path_type=Path),
              help="Write nav_msgs/Odometry with covariance on /vio/odometry and a nav_msgs/Path on /vio/path (MCAP, Foxglove).")
@click.option("--eval", "gt", metavar="GT", help="Evaluate against this ground truth as vio-eval does: a trajectory file or LOG:TOPIC (e.g. run.mcap:/truth/imu_state).")
@click.option("--gt-extrinsic", type=click.Path(), help="With --eval: T_M_C, the left camera in the ground truth's body frame (calib-mocap's output or a synthetic truth JSON); the ground truth is moved to the IMU with it and the VIO's T_I_C1, e.g. to evaluate against the mocap.")
@click.option("--eval-config", type=click.Path(), help="YAML with vio-eval's evaluation parameters for --eval.")
@click.option("--fail-ate", type=float, help="Gate (with --eval): exit 1 if the ATE RMSE exceeds this [m].")
@click.option("--fail-rpe", type=float, help="Gate (with --eval): exit 1 if the mean translational RPE exceeds this [m].")
@click.option("--plot", "plot_dir", type=click.Path(path_type=Path), help="Write PNG plots (trajectory, uncertainty, features, runtime) into this folder.")
@click.option("--init", type=click.Choice(["auto", "static", "truth"]), default="auto", show_default=True,
              help="Start at rest from the IMU (static), from the true state of a synthetic log (truth), or static when the IMU has a still window in which the images do not move either, else truth (auto).")
@click.option("--calib", metavar="PATH|truth", help="Camera calibration: a Kalibr camchain yaml, or 'truth' (the synthetic truth sidecar).  [default: from the log]")
@click.option("--imu-calib", type=click.Path(), help="Kalibr imu.yaml: the IMU noise densities.")
@click.option("--time-shift", type=float, help="t_imu = t_cam + shift [s].  [default: from the calibration, else 0]")
@click.option("--left-topic", help="Left (infra1) image topic.  [default: found by role]")
@click.option("--right-topic", help="Right (infra2) image topic.  [default: found by role]")
@click.option("--accel-topic", help="Accelerometer topic (with --gyro-topic).  [default: found by role]")
@click.option("--gyro-topic", help="Gyroscope topic (with --accel-topic).  [default: found by role]")
@click.option("--imu-topic", help="United IMU topic (sensor_msgs/Imu with both).  [default: found by role]")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def vio(log: Path, config: str | None, overrides: tuple[str, ...], out: Path | None, json_path: Path | None,
        mcap_out: Path | None, gt: str | None, gt_extrinsic: str | None, eval_config: str | None, fail_ate: float | None,
        fail_rpe: float | None, plot_dir: Path | None, init: str, calib: str | None, imu_calib: str | None,
        time_shift: float | None, left_topic: str | None, right_topic: str | None, accel_topic: str | None,
        gyro_topic: str | None, imu_topic: str | None, quiet: bool) -> None:
    """Run stereo visual-inertial odometry over LOG and write the estimate of the IMU frame.

    Prints frames, resets, how the filter started, the features tracked, the runtime per
    stereo pair (front end and filter) and the real-time factor; with --eval GT also vio-eval's
    ATE, RPE and scale-error tables.
    """
    from mavtool.commands.vio_eval import load_checked, resolve_params
    from mavtool.geometry import se3_inverse
    from mavtool.io.extrinsics import read_transform
    from mavtool.io.output import Output, guard_outputs
    from mavtool.io.trajsource import source_path
    from mavtool.metrics.trajectory_gates import check_thresholds
    from mavtool.odometry.plots import PLOT_NAMES

    if gt is None and (fail_ate is not None or fail_rpe is not None or eval_config is not None or gt_extrinsic is not None):
        given = [f for f, v in (("--fail-ate", fail_ate), ("--fail-rpe", fail_rpe), ("--eval-config", eval_config),
                                ("--gt-extrinsic", gt_extrinsic)) if v is not None]
        raise UsageError(f"{', '.join(given)} needs --eval GT (a ground truth to evaluate against)")
    check_thresholds(fail_ate, fail_rpe)
    calib_file = calib if calib is not None and calib != "truth" else None
    guard_outputs(
        [log, config, calib_file, imu_calib, eval_config, gt_extrinsic, source_path(gt) if gt else None],
        [Output("--out", out), Output("--json", json_path), Output("--mcap-out", mcap_out, kind="log"),
         Output("--plot", plot_dir, kind="dir", names=PLOT_NAMES)],
    )
    for option, path in (("--config", config), ("--calib", calib_file), ("--imu-calib", imu_calib),
                         ("--eval-config", eval_config), ("--gt-extrinsic", gt_extrinsic)):
        if path is not None and not Path(path).is_file():
            raise BadInput(path, f"{option}: " + ("is a folder, a file is needed" if Path(path).is_dir() else "no such file"))
    resolve_vio_params(config, overrides, None)  # a bad parameter fails before the log is read
    eval_params = resolve_params(eval_config, {})[0] if gt else None

    said: list[tuple[str, str]] = []
    gt_traj = load_checked(gt, None, None, "ref", said) if gt else None  # before the log: a bad GT fails fast
    T_M_C = read_transform(gt_extrinsic) if gt_extrinsic else None

    from mavtool.odometry.run import run_vio_log
    from mavtool.odometry.sources import open_vio_input

    wall0 = time.perf_counter()  # the real-time factor counts reading the input and the run
    inp = open_vio_input(log, left_topic=left_topic, right_topic=right_topic, accel_topic=accel_topic,
                         gyro_topic=gyro_topic, imu_topic=imu_topic, calib=calib, imu_calib=imu_calib,
                         time_shift=time_shift)
    params = resolve_vio_params(config, overrides, inp.imu_params)
    result = run_vio_log(inp, params, init=cast("InitMethod", init), show_progress=not quiet)
    wall = time.perf_counter() - wall0

    if gt_traj is not None and T_M_C is not None:  # T_W_I = T_W_M T_M_C T_C1_I
        gt_traj = gt_traj.right_multiplied(T_M_C @ se3_inverse(inp.calibration.T_I_C1))
    evaluation = None
    if gt is not None and gt_traj is not None and eval_params is not None:
        evaluation = evaluate_estimate(gt, gt_traj, result.trajectory("vio"), eval_params, log)
        said += [("warning", f"vio: {w}") for w in evaluation.warnings]
    echo_warnings(result.warnings)
    for kind, text in said:
        say(kind, text)
    _write_outputs(result, inp, wall, out=out, json_path=json_path, mcap_out=mcap_out, plot_dir=plot_dir,
                   gt=gt, gt_traj=gt_traj, evaluation=evaluation, eval_params=eval_params)
    if evaluation is not None:
        from mavtool.metrics.trajectory_gates import check_gates

        check_gates([evaluation], fail_ate, fail_rpe)


def _write_outputs(result: VioResult, inp: VioInput, wall: float, *, out: Path | None, json_path: Path | None,
                   mcap_out: Path | None, plot_dir: Path | None, gt: str | None, gt_traj: Trajectory | None,
                   evaluation: EstimateResult | None, eval_params: EvalParams | None) -> None:
    """Write what the options ask for, then print the summary (and the evaluation's tables)."""
    from mavtool.odometry import outputs as vo

    rt = vo.realtime(log_duration(inp), wall)
    written: dict[str, Any] = {"out": None, "mcap_out": None, "json": None, "plot": None}
    if out is not None:
        written["out"] = str(vo.write_tum(out, result))
    if mcap_out is not None:
        written["mcap_out"] = str(vo.write_odometry_mcap(mcap_out, result))
    if plot_dir is not None:
        from mavtool.odometry.plots import gt_in_estimate_frame, plot_run

        gt_W = None
        if evaluation is not None and gt_traj is not None:
            a = evaluation.alignment
            gt_W = gt_in_estimate_frame(evaluation.pairs.ref.p_W, a.R, a.t, a.s)
        paths = plot_run(result, plot_dir, gt_in_W=gt_W, gt_label=gt or "ground truth")
        written["plot"] = [str(p) for p in paths]
        for p in paths:
            click.echo(f"plot: {p}", err=True)
    eval_doc = None
    if evaluation is not None and gt is not None and gt_traj is not None and eval_params is not None:
        from mavtool.metrics.trajectory_report import report_dict

        eval_doc = report_dict(gt, gt_traj, [evaluation], eval_params)
    if json_path is not None:

        written["json"] = str(json_path)
        write_document(json_path, vo.vio_document(result, input_info=input_doc(inp), realtime_info=rt,
                                              eval_doc=eval_doc, outputs=written))
    click.echo(vo.render_summary(result, f"mavtool vio: {inp.path}", rt["factor"]))
    if evaluation is not None and gt_traj is not None and eval_params is not None:
        from mavtool.metrics.trajectory_report import render_report

        click.echo()
        click.echo(render_report(gt_traj, [evaluation], eval_params))

