"""Tasks from an rpg_trajectory_evaluation results folder, read as it is (docs/methods.md §21).

Layouts (rpg's convention: one folder per run, ``<platform>_<alg>_<dataset>``)::

    DIR/<alg>/<platform>_<alg>_<dataset>/              (DIR = .../results/euroc_vislam_mono/laptop)
    DIR/<platform>/<alg>/<platform>_<alg>_<dataset>/   (DIR = .../results/euroc_vislam_mono)

A run folder holds ``stamped_groundtruth.txt`` (``# time x y z qx qy qz qw``, seconds, metres),
``stamped_traj_estimate<N>.txt`` or ``stamped_ba_estimate<N>.txt`` (trial N; without N one
trial) and ``eval_cfg.yaml``. The estimator is the algorithm folder's name, the dataset the
``<dataset>`` part of the run folder's name (``V1_02``); with more than one platform folder the
estimator is ``<platform>/<alg>``, so that runs of one algorithm on two platforms stay apart.

``eval_cfg.yaml`` maps onto vio-eval's options (:class:`~mavtool.metrics.trajectory_eval.EvalParams`):
``align_type`` posyaw | sim3 | se3 | none -> ``align`` of the same name (posyaw: the 4-dof yaw
and translation alignment), ``align_num_frames`` -1 -> ``n_align`` None (all associated poses),
N > 0 -> the first N. Without the file rpg's own defaults apply (sim3 over all frames). Options
given in ``params`` override the file (as vio-eval's flags override its ``--config``). The other
options keep vio-eval's defaults unless ``params`` sets them.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mavtool.errors import BadInput
from mavtool.report.model import Task, make_params

GT_FILE = "stamped_groundtruth.txt"
EVAL_CFG = "eval_cfg.yaml"
#: rpg's estimate files, in the order of preference when one folder holds both kinds
ESTIMATE_KINDS: tuple[str, ...] = ("traj_estimate", "ba_estimate")
#: rpg's align_type -> vio-eval's ``align`` (rpg's posyaw is the yaw + translation alignment)
ALIGN_TYPES: Mapping[str, str] = {"posyaw": "posyaw", "sim3": "sim3", "se3": "se3", "none": "none"}
#: what rpg_trajectory_evaluation assumes without an eval_cfg.yaml
RPG_DEFAULT_CFG: Mapping[str, Any] = {"align_type": "sim3", "align_num_frames": -1}

_ESTIMATE = re.compile(r"^stamped_(traj_estimate|ba_estimate)(\d*)\.txt$")


def trials_in_run_folder(folder: Path) -> list[tuple[int | None, Path]]:
    """The estimate files of one rpg run folder as ``(trial, path)``, trial None for a file without N
    first, then by N. A folder with both kinds keeps ``stamped_traj_estimate*`` (rpg's default)."""
    found: dict[str, list[tuple[int | None, Path]]] = {k: [] for k in ESTIMATE_KINDS}
    for p in Path(folder).iterdir():
        m = _ESTIMATE.match(p.name)
        if m and p.is_file():
            found[m.group(1)].append((int(m.group(2)) if m.group(2) else None, p))
    for kind in ESTIMATE_KINDS:
        if found[kind]:
            return sorted(found[kind], key=lambda tp: -1 if tp[0] is None else tp[0])
    return []


def read_eval_cfg(folder: Path) -> dict[str, Any]:
    """``align_type`` and ``align_num_frames`` of the folder's eval_cfg.yaml (rpg's defaults without one);
    BadInput naming the file for an unknown align_type or a frame count that is not -1 or > 0."""
    from mavtool.io.yamlfile import load_yaml

    path = Path(folder) / EVAL_CFG
    cfg = dict(RPG_DEFAULT_CFG)
    if path.is_file():
        doc = load_yaml(path, "rpg eval_cfg.yaml")
        if doc is not None and not isinstance(doc, Mapping):
            raise BadInput(path, "must be a mapping with align_type and align_num_frames")
        cfg.update({k: v for k, v in (doc or {}).items() if k in RPG_DEFAULT_CFG})
    align_type = str(cfg["align_type"]).strip().lower()
    if align_type not in ALIGN_TYPES:
        raise BadInput(path, f"align_type {cfg['align_type']!r} is not one of {', '.join(ALIGN_TYPES)}")
    n = cfg["align_num_frames"]
    if isinstance(n, bool) or not isinstance(n, int) or not (n == -1 or n > 0):
        raise BadInput(path, f"align_num_frames {n!r} must be -1 (all frames) or a whole number > 0")
    return {"align_type": align_type, "align_num_frames": n}


def eval_options(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """vio-eval's ``align`` and ``n_align`` (None: all poses) for an rpg eval_cfg."""
    n = int(cfg["align_num_frames"])
    return {"align": ALIGN_TYPES[str(cfg["align_type"])], "n_align": None if n == -1 else n}


def dataset_of(run_name: str, alg: str, platform: str | None = None) -> str:
    """The ``<dataset>`` part of ``<platform>_<alg>_<dataset>`` (the whole name if it is not of that form)."""
    if platform is not None and run_name.startswith(f"{platform}_{alg}_"):
        return run_name[len(platform) + len(alg) + 2:]
    _head, sep, tail = run_name.partition(f"_{alg}_")
    if sep and tail:
        return tail
    if run_name.startswith(f"{alg}_") and len(run_name) > len(alg) + 1:
        return run_name[len(alg) + 1:]
    return run_name


def _is_run_folder(p: Path) -> bool:
    return p.is_dir() and ((p / GT_FILE).is_file() or (p / EVAL_CFG).is_file() or bool(trials_in_run_folder(p)))


def run_folders(root: Path) -> list[tuple[str | None, str, Path]]:
    """``(platform, alg, run folder)`` of both layouts under ``root``, sorted by path."""
    root = Path(root)
    if not root.is_dir():
        raise BadInput(root, "no such folder (an rpg results folder is needed)")
    out: list[tuple[str | None, str, Path]] = []
    for a in sorted(p for p in root.iterdir() if p.is_dir()):
        for r in sorted(p for p in a.iterdir() if p.is_dir()):
            if _is_run_folder(r):
                out.append((None, a.name, r))
            else:
                out += [(a.name, r.name, q) for q in sorted(r.iterdir()) if _is_run_folder(q)]
    return out


def run_folder_tasks(folder: Path, estimator: str, dataset: str, name: str, params: Mapping[str, Any] | None = None,
                     gt: str | None = None) -> list[Task]:
    """One vio-eval task per trial of the run folder ``folder``, as :func:`tasks_from_rpg` makes them.

    ``name`` is how the reader names the folder (relative to the rpg root, or as a report config
    spells it): each result's ``source`` is ``name/<estimate file>``, and a folder without ground
    truth is named by it. ``params`` (vio-eval options) go over the folder's eval_cfg.yaml; ``gt``
    (a file or ``LOG:TOPIC``) replaces the folder's ``stamped_groundtruth.txt``.

    Raises:
        BadInput: a bad eval_cfg.yaml (naming it).
    """
    folder = Path(folder)
    cfg = read_eval_cfg(folder)
    options = {**eval_options(cfg), **dict(params or {})}
    options.update({"rpg_align_type": cfg["align_type"], "rpg_align_num_frames": cfg["align_num_frames"]})
    if gt is None and (folder / GT_FILE).is_file():
        gt = str(folder / GT_FILE)
    if gt is None:
        options["rpg_missing_gt"] = name
    inputs = (("gt", gt),) if gt is not None else ()
    return [Task(evaluation="vio-eval", dataset=dataset, estimator=estimator, trial=trial,
                 inputs=(*inputs, ("estimate", str(est))), params=make_params({**options, "source": f"{name}/{est.name}"}))
            for trial, est in trials_in_run_folder(folder)]


def tasks_from_rpg(root: Path, params: Mapping[str, Any] | None = None) -> list[Task]:
    """One vio-eval task per trial of every run folder under ``root`` (see the module docstring).

    ``params`` are vio-eval options (the keys of EvalParams) over the folder's eval_cfg.yaml. The
    task's params also carry ``rpg_align_type`` / ``rpg_align_num_frames`` (the eval_cfg as read)
    and ``source``: the estimate's path relative to ``root``, which becomes the result's ``source``.
    A run folder without ground truth gives tasks without a ``gt`` input and ``rpg_missing_gt``
    naming the folder: :func:`mavtool.report.eval_vio.run_vio_eval` fails them with one line.

    Raises:
        BadInput: ``root`` is not a folder, holds no rpg run folder, or an eval_cfg.yaml is bad.
    """
    root = Path(root)
    folders = run_folders(root)
    if not folders:
        raise BadInput(root, f"no rpg run folder (<alg>/<platform>_<alg>_<dataset>/ with {GT_FILE} and"
                             " stamped_traj_estimate<N>.txt) in it or one level deeper")
    platforms = {p for p, _, _ in folders if p is not None}
    tasks: list[Task] = []
    for platform, alg, folder in folders:
        estimator = f"{platform}/{alg}" if len(platforms) > 1 else alg
        tasks += run_folder_tasks(folder, estimator, dataset_of(folder.name, alg, platform),
                                  folder.relative_to(root).as_posix(), params)
    return sorted(tasks, key=Task.sort_key)


__all__ = ["ALIGN_TYPES", "RPG_DEFAULT_CFG", "dataset_of", "eval_options", "read_eval_cfg", "run_folder_tasks",
           "run_folders", "tasks_from_rpg", "trials_in_run_folder"]
