"""``mavtool vio-eval``: evaluate one or more odometry estimates against ground truth."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import click

from mavtool.errors import BadInput, GateFailed


def _n_align(value: str) -> int | None:
    if value.lower() == "all":
        return None
    try:
        n = int(value)
    except ValueError:
        raise click.BadParameter("a whole number or 'all'") from None
    if n < 2:
        raise click.BadParameter("at least 2 poses (or 'all')")
    return n


@click.command("vio-eval")
@click.argument("gt")
@click.argument("estimates", nargs=-1, required=True)
@click.option("--format", "fmt", type=click.Choice(["auto", "tum", "euroc", "kitti"]), default="auto", show_default=True, help="Format of trajectory files (auto: detect).")
@click.option("--gt-times", type=click.Path(exists=True, dir_okay=False), help="Times file of a KITTI ground truth (seconds, one per line).")
@click.option("--gt-extrinsic", type=click.Path(exists=True, dir_okay=False), help="Right-multiply ground-truth poses by this fixed transform (JSON/YAML: a 4x4, or T_M_C as calib-mocap and synthetic truth files give it), e.g. mocap marker -> camera.")
@click.option("--est-extrinsic", type=click.Path(exists=True, dir_okay=False), help="Right-multiply every estimate's poses by this fixed transform (same file layouts).")
@click.option("--label", "labels", multiple=True, help="Label of each estimate, in order (default: file name or topic).")
@click.option("--config", type=click.Path(exists=True, dir_okay=False), help="YAML with evaluation parameters (the options below override it).")
@click.option("--max-diff", type=float, help="Association tolerance [s].  [default: 0.01]")
@click.option("--t-offset", type=float, help="Offset added to estimate stamps [s].  [default: 0]")
@click.option("--sync", type=click.Choice(["nearest", "interpolate"]), help="Association: nearest stamp (evo's rule) or interpolated ground truth.  [default: nearest]")
@click.option("--align", type=click.Choice(["none", "se3", "sim3", "scale", "posyaw"]), help="Alignment (Umeyama; posyaw = yaw + translation).  [default: se3]")
@click.option("--n-align", help="Align over the first N associated poses, or 'all'.  [default: 100]")
@click.option("--rpe-delta", type=float, help="RPE sub-trajectory length.  [default: 0.5]")
@click.option("--rpe-unit", type=click.Choice(["s", "m", "f"]), help="Unit of --rpe-delta: seconds, metres, frames.  [default: s]")
@click.option("--all-pairs", is_flag=True, default=None, help="RPE over overlapping pairs (one starting at every pose).")
@click.option("--scale-k", type=int, help="Number of sub-trajectories for the scale error.  [default: 10]")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the results as JSON here.")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False), help="Write PNG plots into this folder.")
@click.option("--fail-ate", type=float, help="Gate: exit 1 if any estimate's ATE RMSE exceeds this [m].")
@click.option("--fail-rpe", type=float, help="Gate: exit 1 if any estimate's mean translational RPE exceeds this [m].")
def vio_eval(gt: str, estimates: tuple[str, ...], fmt: str, gt_times: str | None, gt_extrinsic: str | None,
             est_extrinsic: str | None, labels: tuple[str, ...], config: str | None,
             max_diff: float | None, t_offset: float | None, sync: str | None, align: str | None, n_align: str | None,
             rpe_delta: float | None, rpe_unit: str | None, all_pairs: bool | None, scale_k: int | None,
             json_path: str | None, plot_dir: str | None, fail_ate: float | None, fail_rpe: float | None) -> None:
    """Evaluate ESTIMATES against the ground truth GT (thesis Ch. 4).

    GT and each estimate are a trajectory file (TUM, EuRoC csv, KITTI) or LOG:TOPIC, e.g.
    flight.bag:/vrpn_client_node/bebop/pose or run.mcap:/tf:world.base_link.

    Prints ATE, RPE and scale-error tables (thesis Tables 4-1, 4-2, 4-4).
    """
    from mavtool.io.trajsource import load_trajectory
    from mavtool.metrics.evaluate import EvalParams, NotEnoughMatches, evaluate
    from mavtool.metrics.report import render_report, report_dict

    if labels and len(labels) != len(estimates):
        raise click.UsageError(f"--label given {len(labels)} times for {len(estimates)} estimates")
    params = EvalParams.from_yaml(config) if config else EvalParams()
    given: dict[str, Any] = {
        "max_diff": max_diff, "t_offset": t_offset, "sync": sync, "align": align, "rpe_delta": rpe_delta,
        "rpe_unit": rpe_unit, "all_pairs": all_pairs, "scale_k": scale_k,
    }
    overrides = {k: v for k, v in given.items() if v is not None}
    if n_align is not None:
        overrides["n_align"] = _n_align(n_align)  # None means all poses
    params = dataclasses.replace(params, **overrides)
    if params.rpe_unit == "f" and params.rpe_delta != int(params.rpe_delta):
        raise click.UsageError("--rpe-unit f needs a whole number --rpe-delta")
    file_fmt = None if fmt == "auto" else fmt

    from mavtool.io.extrinsics import read_transform

    gt_traj = load_trajectory(gt, file_fmt, gt_times)  # type: ignore[arg-type]
    if gt_extrinsic:
        gt_traj = gt_traj.right_multiplied(read_transform(gt_extrinsic))
    T_est = read_transform(est_extrinsic) if est_extrinsic else None
    results = []
    for k, spec in enumerate(estimates):
        est = load_trajectory(spec, file_fmt)  # type: ignore[arg-type]
        if T_est is not None:
            est = est.right_multiplied(T_est)
        if not est.stamped and gt_traj.stamped and len(est) == len(gt_traj):
            est = dataclasses.replace(est, t=gt_traj.t, stamped=True)  # KITTI: poses pair by index
        if params.rpe_unit == "s" and not (est.stamped and gt_traj.stamped):
            raise click.UsageError(f"{spec}: RPE by seconds needs stamps: give --gt-times for KITTI, or use --rpe-unit f")
        try:
            results.append(evaluate(gt_traj, est, params, labels[k] if labels else None, source=spec))
        except NotEnoughMatches as exc:
            raise BadInput(spec, str(exc)) from None

    click.echo(render_report(gt_traj, results, params))
    if json_path:
        from mavtool.io.output import write_json

        write_json(json_path, report_dict(gt, gt_traj, results, params))
    if plot_dir:
        from mavtool.metrics.plots import plot_evaluation

        for p in plot_evaluation(gt_traj, results, plot_dir):
            click.echo(f"plot: {p}", err=True)
    failed = []
    for r in results:
        d = r.to_dict()
        if fail_ate is not None and not d["ate"]["trans"]["rmse"] <= fail_ate:
            failed.append(f"{r.label}: ATE RMSE {d['ate']['trans']['rmse']:.4g} m > {fail_ate:g} m")
        if fail_rpe is not None and not d["rpe"]["trans"]["mean"] <= fail_rpe:
            failed.append(f"{r.label}: mean RPE {d['rpe']['trans']['mean']:.4g} m > {fail_rpe:g} m")
    if failed:
        raise GateFailed("; ".join(failed))


__all__ = ["Path", "vio_eval"]
