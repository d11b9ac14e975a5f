"""The configuration of ``mavtool report`` (a YAML file; docs/methods.md §21).

    datasets:                         # name -> its files (paths relative to this file's folder)
      V1_02: {gt: gt/V1_02.txt, log: logs/V1_02.bag}   # gt: a trajectory file or LOG:TOPIC
      MH_01: logs/MH_01.bag                             # shorthand: only a log
    evaluations:
      vio-eval:
        params: {align: posyaw, n_align: all, rpe_delta: 0.5, rpe_unit: s, max_diff: 0.01}
        datasets: [V1_02]             # default: every dataset with a gt
        estimators:                   # name -> estimate; {dataset} and {log} are filled in
          S-MSCKF: "runs/S-MSCKF/{dataset}/est_*.txt"   # a glob: one trial per file
          single: "runs/one_{dataset}.txt"               # a file: one run (trial null)
          onboard: "{log}:/vio/odometry"                 # a topic of the dataset's log
          rovio: {rpg: "rpg/laptop/rovio/laptop_rovio_{dataset}"}   # an rpg run folder
          mavtool: {vio: {config: vio.yaml, set: ["filter.max_clones=15"], init: auto}}
      allan: {datasets: [imu_still], accel_topic: /imu/accel, params: {gaps: split}}
      detect: {config: detect.yaml, set: ["detect.t_h=0.4"], truth: auto}
      calib-mocap: {camera_body: /mocap/bebop/pose, pattern: "chessboard:9x6:0.025", params: {alpha: 0.01}}
      sysid: {cmd_topic: /bebop/cmd_vel, body: /mocap/bebop/pose, params: {cmd_timeout_s: 0.2}}
      plan-replay: {goal: [5, 0, 1], solver: fatrop, set: ["mpc.n_steps=20"]}
    gates:
      - "vio-eval.S-MSCKF.V1_02.ate.trans.rmse > 0.3"

vio-eval's ``params`` are the keys of ``mavtool vio-eval --config``. A glob's trials are numbered by
the integer in the file names that tells them apart (``est_3_V1_02.txt`` -> 3: the first place
where every name has an integer and all differ), else by the index in sorted order from 0. An rpg run folder gives its ``stamped_traj_estimate<N>.txt`` (or
``stamped_ba_estimate<N>.txt``) as trials N, its ``stamped_groundtruth.txt`` as ground truth when
the dataset names none, and its ``eval_cfg.yaml`` align_type / align_num_frames unless ``params``
sets align / n_align (without the file rpg's defaults, sim3 over all frames): the tasks are those
``mavtool report --rpg`` makes of the folder (:func:`mavtool.report.rpg.run_folder_tasks`). Each
vio-eval result names its estimate (``source``) as the config writes it, with ``{dataset}`` and
``{log}`` filled in (a glob's file relative to the config's folder), never by the absolute path the
config's own location gives; the tasks carry ``params`` as written, resolved by vio-eval's rules
(:func:`mavtool.metrics.eval_inputs.resolve_params`). An estimator ``{vio: {...}}`` runs ``mavtool vio`` on the dataset's log
(evaluation "vio"; options config, set, init, calib, imu_calib, left_topic, right_topic, imu_topic)
and evaluates its estimate as vio-eval does. The other evaluations run once per dataset with a log;
their options are the command's options and their library parameters go under ``params`` (allan,
calib-mocap, sysid) or ``set`` (detect, plan-replay); files they name (config, camera_in_marker,
obstacle_sizes, pattern_in_landmark, validate) are inputs whose contents the cache key covers.

Errors are one line naming the file and the dotted key (ParamError, exit 2); a glob that matches no
file or an rpg folder without trials is bad input (exit 3).
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavtool.errors import BadInput, ParamError
from mavtool.report.model import Task, make_params

#: the options each evaluation besides vio-eval takes (beside datasets, params, set, config)
OPTIONS: dict[str, tuple[str, ...]] = {
    "allan": ("accel_topic", "gyro_topic", "imu_topic", "rostopic"),
    "detect": ("depth_topic", "pose", "truth"),
    "calib-mocap": ("image_topic", "camera_body", "landmark", "landmark_body", "depth_topic", "pattern"),
    "sysid": ("cmd_topic", "body"),
    "plan-replay": ("goal", "solver", "depth_topic", "pose"),
}
#: options naming files: inputs of the task (their contents enter the cache key)
FILE_OPTIONS: dict[str, tuple[str, ...]] = {
    "allan": ("config",),
    "detect": ("config", "camera_in_marker", "obstacle_sizes"),
    "calib-mocap": ("config", "pattern_in_landmark"),
    "sysid": ("config", "validate"),
    "plan-replay": ("config", "camera_in_marker"),
}
#: evaluations whose library parameters are overrides (``set``) rather than a flat ``params``
SET_EVALUATIONS = ("detect", "plan-replay")
VIO_OPTIONS = ("set", "init", "calib", "left_topic", "right_topic", "imu_topic")
VIO_FILES = ("config", "imu_calib")
_INT = re.compile(r"(\d+)")


@dataclass(frozen=True)
class ReportConfig:
    """The tasks a config asks for and its gates (expressions, as ``--fail-if`` takes them)."""

    tasks: tuple[Task, ...]
    gates: tuple[str, ...]


@dataclass(frozen=True)
class Dataset:
    """A dataset's files: ``gt`` and ``log`` as paths to read, ``log_spec`` the log as the config writes it."""

    name: str
    gt: str | None
    log: str | None
    log_spec: str | None = None


class _Where:
    """Errors naming the config file and the dotted key."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.source = str(path)

    def error(self, key: str, value: Any, problem: str) -> ParamError:
        return ParamError(key, value, problem, self.source)

    def mapping(self, value: Any, key: str) -> Mapping[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, Mapping):
            raise self.error(key, value, "must be a mapping")
        return value

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.error(key, value, "must be a non-empty string")
        return value

    def known(self, m: Mapping[str, Any], allowed: Sequence[str], key: str) -> None:
        for k in m:
            if k not in allowed:
                raise self.error(f"{key}.{k}" if key else str(k), m[k], f"unknown key (known: {', '.join(allowed)})")

    def file(self, value: Any, key: str) -> str:
        """A path relative to the config's folder (LOG:TOPIC keeps its topic)."""
        text = self.string(value, key)
        p = Path(text).expanduser()
        return str(p if p.is_absolute() else self.path.parent / p)


def _name(where: _Where, name: Any, key: str) -> str:
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_\-]+", name):
        raise where.error(key, name, "a name of letters, digits, '-' and '_' (no '.': gates split on it)")
    return name


def load_config(path: str | Path) -> ReportConfig:
    """The tasks and gates of the YAML file ``path``."""
    from mavtool.io.yamlfile import load_yaml

    where = _Where(Path(path))
    doc = where.mapping(load_yaml(path, "report config"), "(top level)")
    where.known(doc, ("datasets", "evaluations", "gates"), "")
    datasets = _datasets(where, doc.get("datasets"))
    evals = where.mapping(doc.get("evaluations"), "evaluations")
    if not evals:
        raise where.error("evaluations", evals, "names no evaluation")
    tasks: list[Task] = []
    for name, spec in evals.items():
        key = f"evaluations.{name}"
        if name == "vio-eval":
            tasks += _vio_eval(where, where.mapping(spec, key), datasets, key)
        elif name in OPTIONS:
            tasks += _library_eval(where, name, where.mapping(spec, key), datasets, key)
        else:
            raise where.error(key, spec, f"unknown evaluation (known: vio-eval, {', '.join(OPTIONS)})")
    gates = doc.get("gates") or []
    if not isinstance(gates, list) or not all(isinstance(g, str) for g in gates):
        raise where.error("gates", gates, "must be a list of expressions like 'vio-eval.EST.DATASET.ate.trans.rmse > 0.3'")
    seen: set[tuple[str, str, str, int]] = set()
    for t in tasks:
        if t.sort_key() in seen:
            raise where.error("evaluations", t.estimator, f"two tasks {t.evaluation} {t.estimator} {t.dataset} trial {t.trial}")
        seen.add(t.sort_key())
    return ReportConfig(tuple(sorted(tasks, key=Task.sort_key)), tuple(gates))


def _datasets(where: _Where, value: Any) -> dict[str, Dataset]:
    m = where.mapping(value, "datasets")
    if not m:
        raise where.error("datasets", value, "names no dataset")
    out = {}
    for name, spec in m.items():
        key = f"datasets.{_name(where, name, 'datasets')}"
        if isinstance(spec, str):
            out[name] = Dataset(name, None, where.file(spec, key), spec)
            continue
        d = where.mapping(spec, key)
        where.known(d, ("gt", "log"), key)
        if not d:
            raise where.error(key, spec, "needs gt or log")
        out[name] = Dataset(name, where.file(d["gt"], f"{key}.gt") if "gt" in d else None,
                            where.file(d["log"], f"{key}.log") if "log" in d else None, d.get("log"))
    return out


def _chosen(where: _Where, spec: Mapping[str, Any], datasets: Mapping[str, Dataset], key: str,
            usable: Callable[[Dataset], bool]) -> list[Dataset]:
    names = spec.get("datasets")
    if names is None:
        return [d for d in datasets.values() if usable(d)]
    if not isinstance(names, list):
        raise where.error(f"{key}.datasets", names, "must be a list of dataset names")
    for n in names:
        if n not in datasets:
            raise where.error(f"{key}.datasets", n, f"no such dataset (known: {', '.join(datasets)})")
    return [datasets[n] for n in names]


def _eval_params(where: _Where, value: Any, key: str) -> dict[str, Any]:
    """vio-eval's ``params`` as written, checked the way vio-eval checks its ``--config`` (errors name
    the key): the tasks carry what the user set, and resolve it as the command does."""
    from mavtool.metrics.eval_inputs import resolve_params

    doc = dict(where.mapping(value, key))
    try:
        resolve_params(doc, where.source)
    except ParamError as exc:
        raise exc.within(key, where.source) from exc
    return doc


def _vio_eval(where: _Where, spec: Mapping[str, Any], datasets: Mapping[str, Dataset], key: str) -> list[Task]:
    where.known(spec, ("params", "datasets", "estimators"), key)
    params = _eval_params(where, spec.get("params"), f"{key}.params")
    ests = where.mapping(spec.get("estimators"), f"{key}.estimators")
    if not ests:
        raise where.error(f"{key}.estimators", spec.get("estimators"), "names no estimator")
    tasks: list[Task] = []
    for est, est_spec in ests.items():
        ekey = f"{key}.estimators.{_name(where, est, f'{key}.estimators')}"
        own_gt = isinstance(est_spec, Mapping) and "rpg" in est_spec  # an rpg folder has its ground truth
        for ds in _chosen(where, spec, datasets, key, (lambda d: True) if own_gt else (lambda d: d.gt is not None)):
            tasks += _estimator_tasks(where, est, est_spec, ds, params, ekey)
    return tasks


#: the placeholders of estimator paths (spelt apart: they are config syntax, not a hint's remedy)
LOG, DATASET = "{" + "log" + "}", "{" + "dataset" + "}"


def _fill(text: str, ds: Dataset, where: _Where, key: str) -> tuple[str, str]:
    """``text`` with the dataset's name and log filled in: the path to read and the spec as written
    (the log as the config names it), which names the estimate in the results."""
    if LOG in text and ds.log is None:
        raise where.error(key, text, f"uses {LOG} but dataset {ds.name} has no log")
    named = text.replace(DATASET, ds.name)
    if named.startswith(LOG):  # the dataset's log is already a path to read
        full = (ds.log or "") + named[len(LOG):]
    else:
        full = where.file(named.replace(LOG, ds.log or ""), key)
    return full, named.replace(LOG, ds.log_spec or "")


def _estimator_tasks(where: _Where, est: str, spec: Any, ds: Dataset, params: Mapping[str, Any], key: str) -> list[Task]:
    if isinstance(spec, str):
        return _glob_tasks(where, est, _fill(spec, ds, where, key), ds, params, key)
    m = where.mapping(spec, key)
    if len(m) != 1 or next(iter(m)) not in ("estimate", "rpg", "vio"):
        raise where.error(key, spec, "one of: a file or glob, {estimate: ...}, {rpg: FOLDER}, {vio: {...}}")
    kind, value = next(iter(m.items()))
    if kind == "estimate":
        return _glob_tasks(where, est, _fill(where.string(value, f"{key}.estimate"), ds, where, key), ds, params, key)
    if kind == "rpg":
        folder = _fill(where.string(value, f"{key}.rpg"), ds, where, f"{key}.rpg")
        return _rpg_tasks(where, est, folder, ds, params, f"{key}.rpg")
    return [_vio_task(where, est, where.mapping(value, f"{key}.vio"), ds, params, f"{key}.vio")]


def _number_trials(paths: Sequence[str]) -> list[tuple[int, str]]:
    """(trial, path): the integer at the first place in the file names where every name has one and
    they all differ (``run_3_V1_02.txt`` -> 3), else the index in sorted order."""
    groups = [[int(n) for n in _INT.findall(Path(p).name)] for p in paths]
    if len({len(g) for g in groups}) == 1:
        for k in range(len(groups[0])):
            ints = [g[k] for g in groups]
            if len(set(ints)) == len(ints):
                return sorted(zip(ints, paths, strict=True))
    return list(enumerate(sorted(paths)))


def _glob_tasks(where: _Where, est: str, pattern: tuple[str, str], ds: Dataset, params: Mapping[str, Any],
                key: str) -> list[Task]:
    """The trials of a file or glob ``pattern`` (path to read, as written); each result's ``source``
    is the file as the config would name it (relative to its folder when the config's is)."""
    full, written = pattern
    gt = ds.gt
    if gt is None:
        raise where.error(key, est, f"dataset {ds.name} has no gt")

    def task(trial: int | None, path: str, source: str) -> Task:
        return Task("vio-eval", ds.name, est, trial, (("gt", gt), ("estimate", path)),
                    make_params({**params, "source": source}))

    if not glob.has_magic(full):
        return [task(None, full, written)]
    found = sorted(glob.glob(full))
    if not found:
        raise BadInput(where.path, f"{key}: {written!r} matches no file for dataset {ds.name}")
    absolute = Path(written).expanduser().is_absolute()
    return [task(n, p, p if absolute else Path(os.path.relpath(p, where.path.parent)).as_posix())
            for n, p in _number_trials(found)]


def _rpg_tasks(where: _Where, est: str, folder: tuple[str, str], ds: Dataset, params: Mapping[str, Any],
               key: str) -> list[Task]:
    """The trials of an rpg run folder (path to read, as written), as ``mavtool report --rpg`` makes
    them (:func:`mavtool.report.rpg.run_folder_tasks`); the dataset's gt, when it names one,
    replaces the folder's."""
    from mavtool.report.rpg import run_folder_tasks, trials_in_run_folder

    path, written = Path(folder[0]), folder[1]
    if not path.is_dir():
        raise BadInput(path, f"{where.source}: {key}: no such rpg run folder")
    if not trials_in_run_folder(path):
        raise BadInput(path, f"{where.source}: {key}: no stamped_traj_estimate<N>.txt in this rpg run folder")
    return run_folder_tasks(path, est, ds.name, written.rstrip("/"), params, ds.gt)


def _vio_task(where: _Where, est: str, spec: Mapping[str, Any], ds: Dataset, params: Mapping[str, Any], key: str) -> Task:
    where.known(spec, (*VIO_OPTIONS, *VIO_FILES), key)
    if ds.log is None or ds.gt is None:
        raise where.error(key, est, f"runs mavtool vio on the log of dataset {ds.name} and needs its log and gt")
    inputs = [("gt", ds.gt), ("log", ds.log)]
    inputs += [(f, where.file(spec[f], f"{key}.{f}")) for f in VIO_FILES if f in spec]
    opts = {k: spec[k] for k in VIO_OPTIONS if k in spec}
    if isinstance(opts.get("set"), str):
        opts["set"] = [opts["set"]]
    return Task("vio", ds.name, est, None, tuple(inputs), make_params({**params, **opts}))


def _library_eval(where: _Where, name: str, spec: Mapping[str, Any], datasets: Mapping[str, Dataset],
                  key: str) -> list[Task]:
    flat = name not in SET_EVALUATIONS
    allowed = ("datasets", *OPTIONS[name], *FILE_OPTIONS[name], "params" if flat else "set")
    where.known(spec, allowed, key)
    opts = {k: spec[k] for k in OPTIONS[name] if k in spec}
    if flat:
        opts.update(_library_params(where, name, spec.get("params"), f"{key}.params"))
    elif "set" in spec:
        sets = spec["set"]
        sets = [sets] if isinstance(sets, str) else sets
        if not isinstance(sets, list) or not all(isinstance(s, str) for s in sets):
            raise where.error(f"{key}.set", sets, "must be a list of SECTION.NAME=VALUE overrides")
        opts["set"] = sets
    files = [(f, where.file(spec[f], f"{key}.{f}")) for f in FILE_OPTIONS[name] if f in spec]
    tasks = []
    for ds in _chosen(where, spec, datasets, key, lambda d: d.log is not None):
        if ds.log is None:
            raise where.error(f"{key}.datasets", ds.name, "has no log")
        tasks.append(Task(name, ds.name, None, None, (("log", ds.log), *files), make_params(opts)))
    return tasks


def _library_params(where: _Where, name: str, value: Any, key: str) -> dict[str, Any]:
    """The ``params`` of allan / calib-mocap / sysid, checked by building the parameter class."""
    from mavtool.calib.allan_analysis import AllanParams
    from mavtool.calib.mocap import CalibMocapParams
    from mavtool.calib.sysid import SysidParams
    from mavtool.params import params_from_document

    cls = {"allan": AllanParams, "calib-mocap": CalibMocapParams, "sysid": SysidParams}[name]
    doc = dict(where.mapping(value, key))
    params_from_document(cls, doc, where.source, key)
    return doc
