"""The result cache: keyed by contents and parameters, atomic, a corrupt entry recomputed; a
re-run recomputes exactly the task whose trial file changed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mavtool.report.cache import InputHasher, ResultCache, default_cache_dir, task_key
from mavtool.report.config import load_config
from mavtool.report.model import Outcome, Task, make_params
from mavtool.report.runner import RunnerSpec, run_tasks
from mavtool.report.summary import build_summary
from tests.report.test_runner import REGISTRY, write_traj


def config(tmp: Path, trials: int = 5) -> Path:
    (tmp / "runs").mkdir()
    write_traj(tmp / "gt_V1_02.txt", 0.0)
    for k in range(trials):
        write_traj(tmp / "runs" / f"est_{k}.txt", 0.01 * (k + 1))
    cfg = tmp / "report.yaml"
    cfg.write_text("datasets: {V1_02: {gt: gt_V1_02.txt}}\n"
                   "evaluations: {vio-eval: {params: {align: posyaw}, estimators: {S-MSCKF: 'runs/est_*.txt'}}}\n")
    return cfg


def cached_flags(cfg: Path, cache: ResultCache) -> dict[int, bool]:
    recs = run_tasks(load_config(cfg).tasks, cache, RunnerSpec(workers=1), registry=REGISTRY)
    doc = json.loads(json.dumps(build_summary(recs)))
    return {t["trial"]: t["cached"] for t in doc["tasks"]}


def test_second_run_recomputes_exactly_the_changed_trial(tmp_path: Path) -> None:
    cfg = config(tmp_path)
    cache = ResultCache(tmp_path / "cache")
    assert cached_flags(cfg, cache) == dict.fromkeys(range(5), False)
    assert cached_flags(cfg, cache) == dict.fromkeys(range(5), True)
    write_traj(tmp_path / "runs" / "est_3.txt", 0.5)  # one trial file changed
    assert cached_flags(cfg, cache) == {0: True, 1: True, 2: True, 3: False, 4: True}
    assert cached_flags(cfg, cache) == dict.fromkeys(range(5), True)


def test_cached_and_fresh_outcomes_are_the_same_document(tmp_path: Path) -> None:
    cfg = config(tmp_path, trials=2)
    cache = ResultCache(tmp_path / "cache")
    tasks = load_config(cfg).tasks
    fresh = build_summary(run_tasks(tasks, cache, RunnerSpec(workers=1), registry=REGISTRY))
    again = build_summary(run_tasks(tasks, cache, RunnerSpec(workers=1), registry=REGISTRY))
    for t in (*fresh["tasks"], *again["tasks"]):
        t.pop("cached")
    assert fresh == again


def test_key_follows_contents_parameters_and_version(tmp_path: Path) -> None:
    a = tmp_path / "a.txt"
    a.write_text("1 2 3\n")
    task = Task("vio-eval", "V1", "E", 0, (("gt", str(a)), ("estimate", str(a))), make_params({"align": "se3"}))
    k0 = task_key(task, InputHasher().task_inputs(task))
    assert k0 == task_key(task, InputHasher().task_inputs(task))
    other = Task("vio-eval", "V1", "E", 0, task.inputs, make_params({"align": "sim3"}))
    assert task_key(other, InputHasher().task_inputs(other)) != k0
    assert task_key(task, InputHasher().task_inputs(task), version="9.9") != k0
    a.write_text("1 2 4\n")
    assert task_key(task, InputHasher().task_inputs(task)) != k0


def test_corrupt_entry_is_recomputed(tmp_path: Path) -> None:
    cache = ResultCache(tmp_path / "c")
    key = "ab" + "0" * 62
    assert cache.store(key, Outcome({"x": 1.5}, {"p": 1}))
    assert cache.load(key) == Outcome({"x": 1.5}, {"p": 1})
    entry = tmp_path / "c" / "ab" / f"{key}.json"
    entry.write_text(entry.read_text()[:10])  # truncated
    assert cache.load(key) is None
    entry.write_text(json.dumps({"key": "other", "result": {}, "protocol": {}}))
    assert cache.load(key) is None
    assert not list((tmp_path / "c" / "ab").glob(".*.tmp"))  # no temporary left behind
    assert ResultCache(None).load(key) is None and not ResultCache(None).store(key, Outcome({}, {}))


def test_default_cache_dir_follows_xdg(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_cache_dir() == tmp_path / "mavtool" / "report"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "mavtool" / "report"
