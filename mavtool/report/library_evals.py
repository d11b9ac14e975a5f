"""The evaluations of a batch report besides vio-eval: each a thin call of the library entry point
of one command (docs/architecture.md, "Where orchestration lives"; docs/methods.md §21).

Each ``run_<name>(task)`` reads the task's inputs by role and its parameters, calls the library
and returns the command's ``--json`` document as the result (per-frame records and wall-clock
times dropped, input paths shortened to file names: :func:`mavtool.report.document.scrubbed`)
and, as the protocol, the parameters used.

Task parameters: the options of the command (``accel_topic``, ``depth_topic``, ...), the fields of
its parameter class (flat, for allan / calib-mocap / sysid), and ``set`` (``SECTION.NAME=VALUE``
overrides, as the command's ``--set``) for detect, plan-replay and vio. File inputs (a parameter
YAML ``config``, ``camera_in_marker``, ``obstacle_sizes``, ``pattern_in_landmark``, ``calib``,
``imu_calib``) are roles of ``Task.inputs``, so that their contents enter the cache key.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from mavtool.errors import BadInput
from mavtool.report.document import normalised, scrubbed
from mavtool.report.model import Outcome, Task


def _need(task: Task, role: str) -> str:
    spec = task.inputs_dict().get(role)
    if spec is None:
        raise BadInput(None, f"{task.evaluation} on {task.dataset}: needs a {role!r} input")
    return spec


def _split(params: Mapping[str, Any], cls: type) -> tuple[dict[str, Any], dict[str, Any]]:
    """``params`` split into the fields of the dataclass ``cls`` and the rest (the command's options)."""
    names = {f.name for f in dataclasses.fields(cls)}
    return ({k: v for k, v in params.items() if k in names}, {k: v for k, v in params.items() if k not in names})


def _outcome(task: Task, doc: Any, protocol: Mapping[str, Any]) -> Outcome:
    return Outcome(normalised(scrubbed(doc, task.inputs)), normalised(scrubbed(dict(protocol), task.inputs)))


def run_allan(task: Task) -> Outcome:
    """``mavtool allan`` on the ``log`` input: the document of ``allan --json``."""
    from mavtool.calib.allan_analysis import AllanParams, allan_from_path
    from mavtool.calib.allan_report import result_to_json

    fields, opts = _split(task.params_dict(), AllanParams)
    config = task.inputs_dict().get("config")
    base = AllanParams.from_yaml(config) if config else AllanParams()
    params = dataclasses.replace(base, **fields)
    res = allan_from_path(_need(task, "log"), opts.get("accel_topic"), opts.get("gyro_topic"), opts.get("imu_topic"),
                          params)
    return _outcome(task, result_to_json(res, opts.get("rostopic")), {**params.as_dict(), **opts})


def run_detect(task: Task) -> Outcome:
    """``mavtool detect`` on the ``log`` input: its ``--json`` document without the frames and runtimes
    (facade and tracking errors under ``eval``)."""
    from mavtool.params import params_from_yaml, with_overrides
    from mavtool.perception.params import ObstacleParams
    from mavtool.perception.run import run_detection

    p = task.params_dict()
    ins = task.inputs_dict()
    params = params_from_yaml(ObstacleParams, ins["config"]) if "config" in ins else ObstacleParams()
    params = with_overrides(params, p.get("set", ()), source="set")
    run = run_detection(_need(task, "log"), params, p.get("depth_topic"), ins.get("pose", p.get("pose")),
                        ins.get("camera_in_marker"), truth=p.get("truth", "auto"), obstacle_sizes=ins.get("obstacle_sizes"),
                        prefetch=False)
    return _outcome(task, run.to_dict(), {**p, "params": params.to_dict()})


def run_calib_mocap(task: Task) -> Outcome:
    """``mavtool calib-mocap`` on the ``log`` input: the document of ``calib-mocap --json``."""
    from mavtool.calib.mocap import CalibMocapParams, read_transform_file
    from mavtool.calib.mocap_calibrate import calibrate_mocap
    from mavtool.calib.mocap_pattern import PatternSpec

    fields, opts = _split(task.params_dict(), CalibMocapParams)
    ins = task.inputs_dict()
    base = CalibMocapParams.from_yaml(ins["config"]) if "config" in ins else CalibMocapParams()
    params = dataclasses.replace(base, **fields)
    markers = opts.get("landmark")
    res = calibrate_mocap(
        _need(task, "log"), params, image_topic=opts.get("image_topic"), camera_body=opts.get("camera_body"),
        landmark_markers=tuple(markers) if markers else None, landmark_body=opts.get("landmark_body"),
        depth_topic=opts.get("depth_topic"), pattern=PatternSpec.parse(opts["pattern"]) if opts.get("pattern") else None,
        T_L_P=read_transform_file(ins["pattern_in_landmark"]) if "pattern_in_landmark" in ins else None,
        show_progress=False,
    )
    return _outcome(task, res.to_dict(), {**dataclasses.asdict(params), **opts})


def run_sysid(task: Task) -> Outcome:
    """``mavtool sysid`` on the ``log`` input (validated on the ``validate`` input when given, else on
    the held-out end of the log): the document of ``sysid --json``."""
    from mavtool.calib.sysid import LogIn, SysidParams, identify_logs
    from mavtool.calib.sysid_read import read_sysid_inputs

    fields, opts = _split(task.params_dict(), SysidParams)
    ins = task.inputs_dict()
    base = SysidParams.from_yaml(ins["config"]) if "config" in ins else SysidParams()
    params = dataclasses.replace(base, **fields)

    def read(path: str) -> LogIn:
        inp, _, body_t = read_sysid_inputs(path, opts.get("cmd_topic"), opts.get("body"), params.u_max)
        return LogIn(inp, path, body_t)

    val = [read(ins["validate"])] if "validate" in ins else []
    res = identify_logs([read(_need(task, "log"))], val, params)
    return _outcome(task, res.to_dict(), {**dataclasses.asdict(params), **opts})


def run_plan_replay(task: Task) -> Outcome:
    """``mavtool plan replay`` on the ``log`` input: its ``--json`` summary (steps and solve times dropped)."""
    import numpy as np

    from mavtool.params import with_overrides
    from mavtool.plan.params import load_plan_params, plan_params_to_dict
    from mavtool.plan.replay import replay_log, replay_to_json

    p = task.params_dict()
    ins = task.inputs_dict()
    params = with_overrides(load_plan_params(ins.get("config")), p.get("set", ()), source="set")
    goal = p.get("goal")
    res = replay_log(_need(task, "log"), params, None if goal is None else np.asarray(goal, dtype=np.float64),
                     p.get("solver"), depth_topic=p.get("depth_topic"), pose=ins.get("pose", p.get("pose")),
                     camera_in_marker=ins.get("camera_in_marker"))
    return _outcome(task, replay_to_json(res), {**p, "params": plan_params_to_dict(params)})


def run_vio(task: Task) -> Outcome:
    """``mavtool vio`` on the ``log`` input, its estimate evaluated against the ``gt`` input as
    vio-eval does (parameters: the EvalParams fields among the task's): the result is the
    ``estimates[0]`` object of that evaluation (metrics named as vio-eval's, ``ate.trans.rmse``)
    with the run's summary under ``vio`` (frames, resets, features, init; no runtimes)."""
    from mavtool.metrics.eval_inputs import evaluate_checked, load_checked, resolve_params
    from mavtool.metrics.trajectory_eval import EvalParams
    from mavtool.odometry.run import run_vio_log
    from mavtool.odometry.sources import open_vio_input
    from mavtool.params import load_yaml, params_from_document, with_overrides
    from mavtool.vio.params import VioParams

    fields, opts = _split(task.params_dict(), EvalParams)
    ins = task.inputs_dict()
    eval_params = resolve_params(fields, "vio-eval parameters")[0]  # as vio-eval resolves its --config
    inp = open_vio_input(_need(task, "log"), calib=ins.get("calib", opts.get("calib")), imu_calib=ins.get("imu_calib"),
                         left_topic=opts.get("left_topic"), right_topic=opts.get("right_topic"),
                         imu_topic=opts.get("imu_topic"))
    doc = load_yaml(ins["config"]) if "config" in ins else None
    params = params_from_document(VioParams, doc, ins["config"]) if "config" in ins else VioParams()
    if inp.imu_params is not None and not (isinstance(doc, Mapping) and "imu" in doc):
        dens = {k: getattr(inp.imu_params, k) for k in ("gyro_white", "gyro_walk", "accel_white", "accel_walk")}
        params = dataclasses.replace(params, imu=dataclasses.replace(params.imu, **dens))
    params = with_overrides(params, opts.get("set", ()), source="set")
    result = run_vio_log(inp, params, init=opts.get("init", "auto"))
    gt = _need(task, "gt")
    gt_traj = load_checked(gt, None, None, "ref")[0]
    ev = evaluate_checked(gt, gt_traj, "mavtool vio", result.trajectory("vio"), eval_params, task.estimator or "vio")
    run = result.to_dict()
    out = {**ev.to_dict(), "vio": {k: run[k] for k in ("frames", "resets", "features", "zupt_frames", "init", "warnings")}}
    protocol = {**dataclasses.asdict(eval_params), "vio_params": dataclasses.asdict(params),
                "init": opts.get("init", "auto")}
    return _outcome(task, out, protocol)
