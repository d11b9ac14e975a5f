"""Parallel runs of ``mavtool report`` (issue 19): speed-up of 2 workers over 1, and the cost of
the Dask path over the local process pool, on the same 40 vio-eval tasks.

Tasks: the rpg example ``euroc_vislam_mono`` (2 algorithms x 2 datasets x 10 trials, posyaw over
all frames as its eval_cfg.yaml says) when it is there, else 40 synthetic trials written here
(2 ground truths of 16k poses at 200 Hz, 2 estimators x 10 noisy, drifting estimates at 20 Hz).
Every run computes every task (no cache). Runners, all in this one process and on the same tasks:

    1 worker          RunnerSpec(workers=1)                  (in this process)
    pool, 2 workers   RunnerSpec(workers=2)                  (a local process pool)
    dask local, 2     RunnerSpec(scheduler="local", workers=2)   (starts and stops a LocalCluster)
    dask tcp, 2       RunnerSpec(scheduler="tcp://127.0.0.1:P")  (a LocalCluster of 2 already running,
                                                                  as a lab's cluster would be)

Each runner runs ``--repeat`` times, interleaved (the order rotates per round) so that a change
of load hits all of them; the median wall time is compared (and the fastest run of each,
the least disturbed). Goals: 1 worker / pool 2 >= 1.7,
dask local / pool <= 1.2. The load average before and after is printed: the machine may be
shared. The summaries of all runners must be byte-identical (checked).

    PYTHONPATH=. python bench/bench_report.py [--rpg DIR | --synthetic] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_RPG = REPO.parent / "shared" / "data" / "trajectories" / "rpg" / "results" / "euroc_vislam_mono"


def _tum(path: Path, t: np.ndarray, xyz: np.ndarray, quat_xyzw: np.ndarray) -> None:
    rows = np.column_stack([t, xyz, quat_xyzw])
    np.savetxt(path, rows, fmt="%.9f", header="timestamp tx ty tz qx qy qz qw")


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    return np.column_stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)])


def synthetic_config(root: Path, n_datasets: int = 2, n_estimators: int = 2, n_trials: int = 10) -> Path:
    """Write ground truths, trials and a report config under ``root``; return the config path."""
    rng = np.random.default_rng(19)
    lines = ["datasets:"]
    for d in range(n_datasets):
        ds = f"S{d + 1}"
        (root / ds).mkdir(parents=True)
        t = np.arange(0.0, 80.0, 1 / 200)  # 16,000 poses at 200 Hz
        xyz = np.column_stack([3 * np.cos(0.2 * t + d), 2 * np.sin(0.3 * t), 1 + 0.3 * np.sin(0.5 * t)])
        yaw = 0.2 * t + d
        _tum(root / ds / "gt.txt", t, xyz, _yaw_quat(yaw))
        lines.append(f"  {ds}: {{gt: {ds}/gt.txt}}")
        for e in range(n_estimators):
            for k in range(n_trials):
                sel = slice(0, None, 10)  # 20 Hz
                drift = np.cumsum(rng.normal(0, 0.002 * (e + 1), (len(t[sel]), 3)), axis=0)
                _tum(root / ds / f"est{e}_{k}.txt", t[sel], xyz[sel] + drift,
                     _yaw_quat(yaw[sel] + rng.normal(0, 0.01, len(t[sel]))))
    lines += ["evaluations:", "  vio-eval:", "    params: {align: posyaw, n_align: all}", "    estimators:"]
    lines += [f"      E{e}: \"{{dataset}}/est{e}_*.txt\"" for e in range(n_estimators)]
    cfg = root / "report.yaml"
    cfg.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return cfg


def load_tasks(args: argparse.Namespace, scratch: Path) -> tuple[list, str]:
    if not args.synthetic and args.rpg.is_dir():
        from mavtool.report.rpg import tasks_from_rpg

        return tasks_from_rpg(args.rpg), f"rpg {args.rpg}"
    from mavtool.report.config import load_config

    return list(load_config(synthetic_config(scratch)).tasks), "synthetic (written by the bench)"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rpg", type=Path, default=DEFAULT_RPG, help="rpg results folder (default: %(default)s)")
    ap.add_argument("--synthetic", action="store_true", help="use synthetic trials even when --rpg exists")
    ap.add_argument("--repeat", type=int, default=3, help="runs per runner (median)")
    args = ap.parse_args()

    from dask.distributed import LocalCluster

    from mavtool.report.cache import ResultCache
    from mavtool.report.document import dumps
    from mavtool.report.runner import RunnerSpec, run_tasks
    from mavtool.report.summary import build_summary

    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench_report_") as tmp:
        tasks, source = load_tasks(args, Path(tmp))
        print(f"tasks: {len(tasks)} from {source}; cores usable: {len(os.sched_getaffinity(0))}")
        cluster = LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                               dashboard_address=":0")
        try:
            runners: dict[str, RunnerSpec] = {
                "1 worker": RunnerSpec(workers=1),
                "pool, 2 workers": RunnerSpec(workers=2),
                "dask local, 2 workers": RunnerSpec(scheduler="local", workers=2),
                "dask tcp, 2 workers": RunnerSpec(scheduler=cluster.scheduler_address),
            }
            times: dict[str, list[float]] = {k: [] for k in runners}
            docs: dict[str, str] = {}
            share: list[float] = []
            names = list(runners)
            for r in range(args.repeat):
                for name in names[r % len(names):] + names[:r % len(names)]:
                    t0, c0 = time.perf_counter(), time.process_time()
                    records = run_tasks(tasks, ResultCache(None), runners[name])
                    times[name].append(time.perf_counter() - t0)
                    if name == "1 worker":  # all in this process: the share of a core it got
                        share.append((time.process_time() - c0) / times[name][-1])
                    docs.setdefault(name, dumps(build_summary(records)))
                    print(f"  round {r + 1} {name:22s} {times[name][-1]:7.2f} s", flush=True)
        finally:
            cluster.close()
    load1 = os.getloadavg()
    med = {k: statistics.median(v) for k, v in times.items()}
    failed = sum(t["status"] != "ok" for t in json.loads(docs["1 worker"])["tasks"])
    same = len(set(docs.values())) == 1
    print(f"\nmedian wall time of {args.repeat} runs [s]:")
    for k, v in med.items():
        print(f"  {k:22s} {v:7.2f}   (runs: {', '.join(f'{x:.2f}' for x in times[k])})")
    speedup = med["1 worker"] / med["pool, 2 workers"]
    overhead = med["dask local, 2 workers"] / med["pool, 2 workers"]
    overhead_tcp = med["dask tcp, 2 workers"] / med["pool, 2 workers"]
    print(f"speed-up 2 workers vs 1 (pool):          {speedup:.2f}x   (goal >= 1.7x)")
    print(f"Dask --scheduler local vs pool (2 each):  {overhead:.2f}x   (goal <= 1.2x; includes the cluster start)")
    print(f"Dask on a running cluster vs pool:        {overhead_tcp:.2f}x")
    best = {k: min(v) for k, v in times.items()}  # the least disturbed run of each
    print(f"same from the fastest run of each: speed-up {best['1 worker'] / best['pool, 2 workers']:.2f}x, "
          f"Dask local / pool {best['dask local, 2 workers'] / best['pool, 2 workers']:.2f}x, "
          f"Dask running cluster / pool {best['dask tcp, 2 workers'] / best['pool, 2 workers']:.2f}x")
    print(f"summary.json identical across runners: {same}; failed tasks: {failed}")
    print(f"CPU time / wall time of the 1-worker runs: {', '.join(f'{x:.2f}' for x in share)} "
          "(1.0: it had a core to itself; less: the machine was busy)")
    print(f"load average (1, 5, 15 min) before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}; "
          f"after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    return 0 if same and failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
