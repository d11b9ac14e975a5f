"""Running the tasks of a batch report: in this process, a local process pool, or a Dask
cluster; every run gives the same records (docs/methods.md §21).

The runner hashes each task's inputs here, answers what the cache holds, and sends the rest to
the workers as ``(entry, task)`` with :func:`execute` (a top-level function: the same in a
process pool and on a Dask worker). A worker resolves the evaluation, runs it and returns its
outcome as plain JSON values, or the task's one-line error: a failed task does not stop the
others. The records come back ordered by task (:meth:`Task.sort_key`), not by completion.

Runners: ``workers == 1`` runs in this process; otherwise a
:class:`concurrent.futures.ProcessPoolExecutor` of ``workers`` processes (default: the cores this
process may use); ``scheduler="tcp://HOST:8786"`` an existing Dask cluster
(``dask.distributed.Client(address)``), ``scheduler="local"`` a ``LocalCluster`` of ``workers``
single-threaded processes on the loopback interface, dashboard off. Ctrl-C cancels what is
queued, stops the pool's processes (or closes the client and cluster) and re-raises.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import signal
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavtool.errors import BadInput
from mavtool.report.cache import InputHasher, ResultCache, task_key
from mavtool.report.document import normalised
from mavtool.report.evaluations import EVALUATIONS, Entry, lookup, resolve
from mavtool.report.model import Outcome, Task

#: a completed task as a worker returns it: ("ok", result, protocol) or ("failed", error, None)
Payload = tuple[str, Any, Any]
#: wraps the stream of completions (iterable, length) -> iterable, e.g. a progress bar
ProgressFn = Callable[[Iterable[Any], int], Iterable[Any]]

MAX_ERROR = 300


@dataclass(frozen=True)
class TaskRecord:
    """One task's outcome in a report: ``status`` "ok" (``outcome`` set) or "failed" (``error``, one
    line); ``cached`` when the outcome came from the cache; ``input_hashes`` (role, sha256)."""

    task: Task
    status: str
    error: str | None
    cached: bool
    outcome: Outcome | None
    input_hashes: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class RunnerSpec:
    """Where tasks run: ``scheduler`` None (local pool), "local" (a LocalCluster) or a Dask address;
    ``workers`` processes (None: the usable cores)."""

    scheduler: str | None = None
    workers: int | None = None

    def n_workers(self) -> int:
        if self.workers is not None:
            return self.workers
        try:
            return len(os.sched_getaffinity(0))
        except AttributeError:  # pragma: no cover - not Linux
            return os.cpu_count() or 1


def one_line(exc: BaseException, task: Task) -> str:
    """The task's error as one line, input paths shortened to their file names."""
    text = str(exc) if isinstance(exc, BadInput) else f"{type(exc).__name__}: {exc}"
    for _, spec in task.inputs:
        for form in {str(Path(spec).resolve().parent), str(Path(spec).parent)} - {"", "."}:
            text = text.replace(form + os.sep, "")
    text = " ".join(text.split())
    return text if len(text) <= MAX_ERROR else text[: MAX_ERROR - 3] + "..."


def execute(entry: Entry, task: Task) -> Payload:
    """Run one task (in a worker): its outcome as JSON values, or its one-line error."""
    try:
        out = resolve(entry)(task)
        return ("ok", normalised(out.result), normalised(out.protocol))
    except Exception as exc:  # any failure of one task is that task's result
        return ("failed", one_line(exc, task), None)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the parent, which stops the pool


def _in_process(jobs: Sequence[tuple[int, Entry, Task]]) -> Iterator[tuple[int, Payload]]:
    for i, entry, task in jobs:
        yield i, execute(entry, task)


def _pool(jobs: Sequence[tuple[int, Entry, Task]], n: int) -> Iterator[tuple[int, Payload]]:
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ex = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"), initializer=_ignore_sigint)
    try:
        futures = {ex.submit(execute, entry, task): (i, task) for i, entry, task in jobs}
        for f in as_completed(futures):
            i, task = futures[f]
            try:
                yield i, f.result()
            except Exception as exc:  # the worker process died (a crash, out of memory)
                yield i, ("failed", one_line(exc, task), None)
    except BaseException:
        procs = list(getattr(ex, "_processes", {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        raise
    ex.shutdown(wait=True)


def absolute_inputs(task: Task) -> Task:
    """``task`` with its input files as absolute paths (a ``LOG:TOPIC`` spec keeps its topic): a
    cluster's workers run in folders of their own, where relative paths name nothing."""
    from mavtool.io.trajsource import split_spec

    def absolute(spec: str) -> str:
        path, topic = split_spec(spec)
        return str(path.resolve()) if topic is None else f"{path.resolve()}:{topic}"

    return dataclasses.replace(task, inputs=tuple((role, absolute(spec)) for role, spec in task.inputs))


def _dask(jobs: Sequence[tuple[int, Entry, Task]], spec: RunnerSpec) -> Iterator[tuple[int, Payload]]:
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if spec.scheduler == "local":
        cluster = LocalCluster(n_workers=spec.n_workers(), processes=True, threads_per_worker=1, host="127.0.0.1",
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(spec.scheduler)
    try:
        futures = [client.submit(execute, entry, absolute_inputs(task), pure=False) for _, entry, task in jobs]
        index = {f.key: (i, task) for f, (i, _, task) in zip(futures, jobs, strict=True)}
        for f in as_completed(futures):
            i, task = index[f.key]
            try:
                yield i, f.result()
            except Exception as exc:  # the worker died, or the cluster went away
                yield i, ("failed", one_line(exc, task), None)
    finally:
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()


def completions(jobs: Sequence[tuple[int, Entry, Task]], spec: RunnerSpec) -> Iterator[tuple[int, Payload]]:
    """The payloads of ``jobs`` as they complete, on the runner ``spec`` chooses."""
    if not jobs:
        return iter(())
    if spec.scheduler is not None:
        return _dask(jobs, spec)
    n = min(spec.n_workers(), len(jobs))
    return _in_process(jobs) if n <= 1 else _pool(jobs, n)


def run_tasks(tasks: Sequence[Task], cache: ResultCache, spec: RunnerSpec = RunnerSpec(),
              registry: Mapping[str, Entry] | None = None, progress: ProgressFn | None = None) -> list[TaskRecord]:
    """Run ``tasks`` (outcomes from ``cache`` where it has them) and return their records in task order."""
    reg = EVALUATIONS if registry is None else registry
    for name in sorted({t.evaluation for t in tasks}):
        if name not in reg:
            lookup(name, reg)  # UsageError naming the known ones
    hasher = InputHasher()
    records: dict[int, TaskRecord] = {}
    jobs: list[tuple[int, Entry, Task]] = []
    keys: dict[int, str] = {}
    hashes: dict[int, tuple[tuple[str, str], ...]] = {}
    for i, task in enumerate(tasks):
        try:
            hashes[i] = hasher.task_inputs(task)
        except BadInput as exc:
            records[i] = TaskRecord(task, "failed", one_line(exc, task), False, None, ())
            continue
        keys[i] = task_key(task, hashes[i])
        hit = cache.load(keys[i])
        if hit is not None:
            records[i] = TaskRecord(task, "ok", None, True, hit, hashes[i])
        else:
            jobs.append((i, reg[task.evaluation], task))
    stream: Iterable[tuple[int, Payload]] = completions(jobs, spec)
    if progress is not None and jobs:
        stream = progress(stream, len(jobs))
    for i, (status, a, b) in stream:
        task = tasks[i]
        if status == "ok":
            outcome = Outcome(a, b)
            cache.store(keys[i], outcome)
            records[i] = TaskRecord(task, "ok", None, False, outcome, hashes[i])
        else:
            records[i] = TaskRecord(task, "failed", str(a), False, None, hashes[i])
    return sorted(records.values(), key=lambda r: r.task.sort_key())
