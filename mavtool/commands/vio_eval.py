"""``mavtool vio-eval``: evaluate one or more odometry estimates against ground truth.

Exit codes: 0 done, 1 a gate failed, 2 a usage error (a parameter out of range, an output
that would overwrite an input), 3 bad input (a missing or unreadable file, degenerate data:
the one line names the file). Warnings on weak results (see :mod:`mavtool.metrics.checks`)
go to stderr, one line each, and into the JSON of their estimate.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from mavtool.commands.messages import say, write_document
from mavtool.errors import BadInput, ParamError, UsageError
from mavtool.metrics.eval_inputs import bad_input

if TYPE_CHECKING:
    from mavtool.metrics.checks import Side
    from mavtool.metrics.trajectory_eval import EvalParams
    from mavtool.trajectory import Trajectory


def _n_align(value: str) -> int | None:
    if value.strip().lower() == "all":
        return None
    try:
        return int(value)
    except ValueError:
        raise ParamError("n_align", value, "must be a whole number of poses or 'all'") from None


class _Offset(click.ParamType):
    """A number of seconds, or ``auto``."""

    name = "seconds|auto"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, float) or str(value).strip().lower() == "auto":
            return value if isinstance(value, float) else "auto"
        try:
            return float(value)
        except ValueError:
            self.fail(f"{value!r} is not a number of seconds or 'auto'.", param, ctx)


def _input_file(option: str, path: str | None) -> None:
    """BadInput (exit 3) for an input file option naming a missing file or a folder."""
    if path is None:
        return
    p = Path(path)
    if not p.exists():
        raise BadInput(p, f"{option}: no such file")
    if p.is_dir():
        raise BadInput(p, f"{option}: is a folder, a file is needed")


def resolve_params(config: str | None, flags: Mapping[str, Any]) -> tuple[EvalParams, frozenset[str]]:
    """The parameters of ``--config`` (checked alone, errors name the file) with the flags over them,
    and the names the user set in either (:func:`mavtool.metrics.eval_inputs.resolve_params`)."""
    from mavtool.metrics.eval_inputs import resolve_params as resolve
    from mavtool.params import load_yaml

    return resolve(load_yaml(config) if config else None, config or None, flags)


def load_checked(spec: str, fmt: str | None, times: str | None, side: Side, said: list[tuple[str, str]]) -> Trajectory:
    """The trajectory of ``spec``, checked (BadInput naming its file); numerical warnings go to ``said``."""
    from mavtool.metrics.eval_inputs import load_checked as load

    traj, numeric = load(spec, fmt, times, side)
    said += [("warning", f"{spec}: {w}") for w in numeric]
    return traj


@click.command("vio-eval")
@click.argument("gt")
@click.argument("estimates", nargs=-1, required=True)
@click.option("--format", "fmt", type=click.Choice(["auto", "tum", "euroc", "kitti"]), default="auto", show_default=True, help="Format of trajectory files (auto: detect).")
@click.option("--gt-times", help="Times file of a KITTI ground truth (seconds, one per line).")
@click.option("--gt-extrinsic", help="Right-multiply ground-truth poses by this fixed transform (JSON/YAML: a 4x4, or T_M_C as calib-mocap and synthetic truth files give it), e.g. mocap marker -> camera.")
@click.option("--est-extrinsic", help="Right-multiply every estimate's poses by this fixed transform (same file layouts).")
@click.option("--label", "labels", multiple=True, help="Label of each estimate, in order (default: file name or topic).")
@click.option("--config", help="YAML with evaluation parameters (the options below override it).")
@click.option("--max-diff", type=float, help="Association tolerance [s].  [default: 0.01]")
@click.option("--t-offset", type=_Offset(), help="Offset added to estimate stamps [s] (t_gt = t_est + offset), or 'auto': estimated from the angular rates of each estimate and its ground truth, reported in the output.  [default: 0]")
@click.option("--sync", type=click.Choice(["nearest", "interpolate"]), help="Association: nearest stamp (evo's rule) or interpolated ground truth.  [default: nearest]")
@click.option("--align", type=click.Choice(["none", "se3", "sim3", "scale", "posyaw"]), help="Alignment (Umeyama; posyaw = yaw + translation).  [default: se3]")
@click.option("--n-align", help="Align over the first N associated poses (se3/sim3: N >= 3, posyaw/scale: N >= 2), or 'all'.  [default: 100]")
@click.option("--rpe-delta", type=float, help="RPE sub-trajectory length.  [default: 0.5 s, or 1 frame with --rpe-unit f]")
@click.option("--rpe-unit", type=click.Choice(["s", "m", "f"]), help="Unit of --rpe-delta: seconds, metres, frames.  [default: s; f for a KITTI ground truth without times]")
@click.option("--all-pairs", is_flag=True, default=None, help="RPE over overlapping pairs (one starting at every pose).")
@click.option("--scale-k", type=int, help="Number of sub-trajectories for the scale error.  [default: 10]")
@click.option("--json", "json_path", help="Write the results as JSON here.")
@click.option("--plot", "plot_dir", help="Write PNG plots into this folder.")
@click.option("--fail-ate", type=float, help="Gate: exit 1 if any estimate's ATE RMSE exceeds this [m].")
@click.option("--fail-rpe", type=float, help="Gate: exit 1 if any estimate's mean translational RPE exceeds this [m].")
def vio_eval(gt: str, estimates: tuple[str, ...], fmt: str, gt_times: str | None, gt_extrinsic: str | None,
             est_extrinsic: str | None, labels: tuple[str, ...], config: str | None,
             max_diff: float | None, t_offset: float | str | None, sync: str | None, align: str | None, n_align: str | None,
             rpe_delta: float | None, rpe_unit: str | None, all_pairs: bool | None, scale_k: int | None,
             json_path: str | None, plot_dir: str | None, fail_ate: float | None, fail_rpe: float | None) -> None:
    """Evaluate ESTIMATES against the ground truth GT (thesis Ch. 4).

    GT and each estimate are a trajectory file (TUM, EuRoC csv, KITTI) or LOG:TOPIC, e.g.
    flight.bag:/vrpn_client_node/bebop/pose or run.mcap:/tf:world.base_link.

    Prints ATE, RPE and scale-error tables (thesis Tables 4-1, 4-2, 4-4). Warnings on weak
    results (an alignment window without motion, few RPE pairs, near-zero path lengths)
    go to stderr and into the JSON.
    """
    from mavtool.io.output import Output, guard_outputs
    from mavtool.io.trajsource import is_log_spec, source_path
    from mavtool.metrics.eval_inputs import evaluate_checked, frames_for_unstamped, option_spelling
    from mavtool.metrics.trajectory_gates import check_gates, check_thresholds
    from mavtool.metrics.trajectory_plots import PLOT_NAMES
    from mavtool.metrics.trajectory_report import render_report, report_dict

    if labels and len(labels) != len(estimates):
        raise UsageError(f"--label given {len(labels)} times for {len(estimates)} estimates")
    check_thresholds(fail_ate, fail_rpe)
    guard_outputs(
        [source_path(gt), *(source_path(e) for e in estimates), gt_times, gt_extrinsic, est_extrinsic, config],
        [Output("--json", json_path), Output("--plot", plot_dir, kind="dir", names=PLOT_NAMES)],
    )
    for option, path in (("--config", config), ("--gt-times", gt_times), ("--gt-extrinsic", gt_extrinsic),
                         ("--est-extrinsic", est_extrinsic)):
        _input_file(option, path)
    flags: dict[str, Any] = {
        "max_diff": max_diff, "t_offset": t_offset, "sync": sync, "align": align, "rpe_delta": rpe_delta,
        "rpe_unit": rpe_unit, "all_pairs": all_pairs, "scale_k": scale_k,
        "n_align": None if n_align is None else _n_align(n_align),
    }
    params, given = resolve_params(config, {k: v for k, v in flags.items() if k != "n_align"})
    if n_align is not None:
        params = dataclasses.replace(params, n_align=flags["n_align"])  # None means all poses
        given |= {"n_align"}
    file_fmt = None if fmt == "auto" else fmt
    if gt_times is not None:
        from mavtool.io.trajfile import detect_format

        if is_log_spec(gt) or (file_fmt or detect_format(gt)) != "kitti":
            raise UsageError(f"--gt-times is for a KITTI ground truth without stamps; {gt} has its own stamps")

    from mavtool.io.extrinsics import read_transform

    T_gt = read_transform(gt_extrinsic) if gt_extrinsic else None
    T_est = read_transform(est_extrinsic) if est_extrinsic else None
    said: list[tuple[str, str]] = []  # notes and warnings, printed once nothing can fail any more
    gt_traj = load_checked(gt, file_fmt, gt_times, "ref", said)
    if T_gt is not None:
        gt_traj = gt_traj.right_multiplied(T_gt)
    if not gt_traj.stamped:
        params, note = frames_for_unstamped(params, given, gt, option_spelling)
        said += [("note", note)] if note else []
    ests = []
    for spec in estimates:  # every input read before any work: a bad file fails fast, alone
        est = load_checked(spec, file_fmt, None, "est", said)
        ests.append(est.right_multiplied(T_est) if T_est is not None else est)
    results = [evaluate_checked(gt, gt_traj, spec, est, params, labels[k] if labels else None)
               for k, (spec, est) in enumerate(zip(estimates, ests, strict=True))]
    said += [("warning", f"{r.label}: {w}") for r in results for w in r.warnings]
    for kind, text in said:  # after every estimate is evaluated: an error above stays the only line
        say(kind, text)

    click.echo(render_report(gt_traj, results, params))
    if json_path:

        write_document(json_path, report_dict(gt, gt_traj, results, params))
    if plot_dir:
        from mavtool.metrics.trajectory_plots import plot_evaluation

        for p in plot_evaluation(gt_traj, results, plot_dir):
            click.echo(f"plot: {p}", err=True)
    check_gates(results, fail_ate, fail_rpe)


__all__ = ["Path", "bad_input", "load_checked", "resolve_params", "vio_eval"]
