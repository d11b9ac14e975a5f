"""The runner: failed tasks stay alone, and the in-process, process-pool and Dask runners give
byte-identical summaries (docs/methods.md §21)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from mavtool.errors import BadInput
from mavtool.report.cache import ResultCache
from mavtool.report.document import dumps
from mavtool.report.model import Outcome, Task, make_params
from mavtool.report.runner import RunnerSpec, run_tasks
from mavtool.report.summary import build_summary


def fake_eval(task: Task) -> Outcome:
    """A cheap deterministic evaluation: RMS of the position differences of two TUM-like files
    (row by row), and the number of rows; a file holding 'bad' fails."""
    ins = task.inputs_dict()
    for role in ("gt", "estimate"):
        if "bad" in Path(ins[role]).read_text():
            raise BadInput(ins[role], "holds 'bad'")
    gt = np.loadtxt(ins["gt"], ndmin=2)
    est = np.loadtxt(ins["estimate"], ndmin=2)
    d = np.linalg.norm(gt[:, 1:4] - est[:, 1:4], axis=1)
    scale = float(task.params_dict().get("scale", 1.0))
    return Outcome({"ate": {"trans": {"rmse": scale * float(np.sqrt(np.mean(d**2))), "max": float(d.max())}},
                    "rows": len(d), "ok": True}, {"scale": scale, "rows_compared": len(d)})


REGISTRY = {"vio-eval": fake_eval}


def write_traj(path: Path, offset: float, n: int = 20) -> Path:
    t = np.arange(n, dtype=float)
    xyz = np.column_stack([t, np.sin(t), np.zeros(n)]) + offset * np.cos(3 * t)[:, None]
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    np.savetxt(path, np.column_stack([t, xyz, q]), fmt="%.9f")
    return path


def make_tasks(root: Path, trials: int = 4) -> list[Task]:
    gt = write_traj(root / "gt.txt", 0.0)
    tasks = []
    for est in ("A-1", "B_2"):
        for k in range(trials):
            p = write_traj(root / f"{est}_{k}.txt", 0.01 * (k + 1) * (2 if est == "B_2" else 1))
            tasks.append(Task("vio-eval", "V1_02", est, k, (("gt", str(gt)), ("estimate", str(p))),
                              make_params({"scale": 1.0})))
    return tasks


@pytest.fixture()
def by_value() -> Iterator[None]:
    """Dask workers get this module's functions by value (they need not import the tests)."""
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        yield
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def test_failed_task_does_not_stop_the_others(tmp_path: Path) -> None:
    tasks = make_tasks(tmp_path, trials=3)
    (tmp_path / "A-1_1.txt").write_text("bad\n")
    recs = run_tasks(tasks, ResultCache(None), RunnerSpec(workers=1), registry=REGISTRY)
    status = {(r.task.estimator, r.task.trial): r.status for r in recs}
    assert status.pop(("A-1", 1)) == "failed"
    assert set(status.values()) == {"ok"}
    failed = next(r for r in recs if r.status == "failed")
    assert failed.error == "A-1_1.txt: holds 'bad'"  # one line, no absolute path
    assert str(tmp_path) not in dumps(build_summary(recs))


def test_records_in_task_order_with_the_values_of_the_evaluation(tmp_path: Path) -> None:
    tasks = make_tasks(tmp_path, trials=3)
    recs = run_tasks(list(reversed(tasks)), ResultCache(None), RunnerSpec(workers=1), registry=REGISTRY)
    assert [r.task for r in recs] == sorted(tasks, key=Task.sort_key)
    for r in recs:  # the value computed here independently of the runner
        ins = r.task.inputs_dict()
        d = np.loadtxt(ins["gt"])[:, 1:4] - np.loadtxt(ins["estimate"])[:, 1:4]
        assert r.outcome is not None
        assert r.outcome.result["ate"]["trans"]["rmse"] == pytest.approx(np.sqrt((d**2).sum(1).mean()), rel=1e-12)


def test_missing_input_fails_that_task(tmp_path: Path) -> None:
    tasks = make_tasks(tmp_path, trials=2)
    (tmp_path / "B_2_0.txt").unlink()
    recs = run_tasks(tasks, ResultCache(None), RunnerSpec(workers=1), registry=REGISTRY)
    bad = [r for r in recs if r.status == "failed"]
    assert [(r.task.estimator, r.task.trial) for r in bad] == [("B_2", 0)]
    assert bad[0].error is not None and "no such file" in bad[0].error


def test_runners_give_byte_identical_summaries(tmp_path: Path, by_value: None) -> None:
    """In this process, a pool of 2 processes, a LocalCluster of 2 single-threaded worker processes on
    loopback started here (reached by its tcp:// address, as a lab's cluster is), and the one
    ``--scheduler local --workers 2`` starts."""
    from dask.distributed import LocalCluster

    tasks = make_tasks(tmp_path)
    (tmp_path / "B_2_3.txt").write_text("bad\n")  # a failed task too
    texts = {}
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        address = str(cluster.scheduler_address)
        assert address.startswith("tcp://127.0.0.1:")
        for name, spec in (("one", RunnerSpec(workers=1)), ("pool", RunnerSpec(workers=2)),
                           ("address", RunnerSpec(scheduler=address))):
            texts[name] = dumps(build_summary(run_tasks(tasks, ResultCache(None), spec, registry=REGISTRY)))
    texts["local"] = dumps(build_summary(run_tasks(tasks, ResultCache(None), RunnerSpec(scheduler="local", workers=2),
                                                   registry=REGISTRY)))
    assert texts["one"] == texts["pool"] == texts["address"] == texts["local"]
    assert '"status": "failed"' in texts["one"] and '"status": "ok"' in texts["one"]
    assert texts["one"].count('"cached": false') == len(tasks)


def test_dask_tasks_get_absolute_inputs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A cluster's workers run in their own folders: the runner sends absolute input paths,
    a LOG:TOPIC spec keeping its topic."""
    from mavtool.report.runner import absolute_inputs

    log = tmp_path / "run.mcap"
    log.write_bytes(b"")
    (tmp_path / "gt.txt").write_text("0 0 0 0 0 0 0 1\n")
    monkeypatch.chdir(tmp_path)
    task = Task("vio-eval", "d", inputs=(("gt", "gt.txt"), ("estimate", "run.mcap:/vio/odom"), ("x", "missing.txt")))
    got = absolute_inputs(task).inputs
    assert got == (("gt", str(tmp_path / "gt.txt")), ("estimate", f"{log}:/vio/odom"), ("x", str(tmp_path / "missing.txt")))
