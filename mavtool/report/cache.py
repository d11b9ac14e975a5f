"""The result cache of a batch report: one JSON file per task outcome, under the hash of what
determines it (docs/methods.md §21).

Key = sha256 of the canonical JSON of: the evaluation, the task's estimator, dataset and trial
(they label the result), its parameters, the mavtool version, and per input in role order the
role, the file name and the sha256 of the content (a folder: of its files' relative paths and
contents; ``LOG:TOPIC``: of the log and the topic). A changed input, parameter or version gives
a new key; the old entry stays until the folder is cleared. Entries are written atomically (a
temporary file renamed onto the entry); an entry that does not read back as an outcome (a
truncated or foreign file) is computed again and overwritten.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mavtool import __version__
from mavtool.errors import BadInput
from mavtool.report.model import Outcome, Task

_CHUNK = 1 << 20


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/mavtool/report``, else ``~/.cache/mavtool/report``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mavtool" / "report"


def file_sha256(path: Path) -> str:
    """sha256 hex of a file's bytes, or of a folder's files (sorted relative paths and contents)."""
    h = hashlib.sha256()
    if path.is_dir():
        for p in sorted(q for q in path.rglob("*") if q.is_file()):
            h.update(p.relative_to(path).as_posix().encode() + b"\0" + file_sha256(p).encode())
        return h.hexdigest()
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


@dataclass
class InputHasher:
    """Content hashes of task inputs, each file read once per run."""

    memo: dict[str, str] = field(default_factory=dict)

    def spec_sha256(self, spec: str) -> str:
        """sha256 hex of what ``spec`` reads (a file, a folder, or a ``LOG:TOPIC``); BadInput when it
        does not exist or cannot be read."""
        from mavtool.io.trajsource import split_spec

        path, topic = split_spec(spec)
        key = str(path)
        if key not in self.memo:
            if not path.exists():
                raise BadInput(path, "no such file or folder")
            try:
                self.memo[key] = file_sha256(path)
            except OSError as exc:
                raise BadInput(path, f"cannot be read ({exc.strerror or exc})") from exc
        if topic is None:
            return self.memo[key]
        return hashlib.sha256((self.memo[key] + "\0:" + topic).encode()).hexdigest()

    def task_inputs(self, task: Task) -> tuple[tuple[str, str], ...]:
        """(role, content sha256) of the task's inputs in role order."""
        return tuple((role, self.spec_sha256(spec)) for role, spec in task.inputs)


def task_key(task: Task, input_hashes: Iterable[tuple[str, str]], version: str = __version__) -> str:
    """The cache key of ``task`` (sha256 hex; see the module docstring)."""
    names = [Path(spec).name for _, spec in task.inputs]
    doc = {
        "evaluation": task.evaluation, "estimator": task.estimator, "dataset": task.dataset, "trial": task.trial,
        "params": [[k, v] for k, v in task.params], "version": version,
        "inputs": [[role, name, h] for (role, h), name in zip(input_hashes, names, strict=True)],
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=_freeze_default)
    return hashlib.sha256(text.encode()).hexdigest()


def _freeze_default(obj: Any) -> Any:
    return repr(obj)


@dataclass(frozen=True)
class ResultCache:
    """The cache folder (None: caching off)."""

    root: Path | None

    def _path(self, key: str) -> Path:
        assert self.root is not None
        return self.root / key[:2] / f"{key}.json"

    def load(self, key: str) -> Outcome | None:
        """The cached outcome of ``key``; None when absent, off, or not a readable outcome."""
        if self.root is None:
            return None
        try:
            doc = json.loads(self._path(key).read_text(encoding="utf-8"))
            if doc.get("key") != key or not isinstance(doc["result"], dict) or not isinstance(doc["protocol"], dict):
                return None
            return Outcome(doc["result"], doc["protocol"])
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return None

    def store(self, key: str, outcome: Outcome) -> bool:
        """Write the entry atomically; False (nothing written) when the folder is not writable."""
        if self.root is None:
            return False
        dest = self._path(key)
        text = json.dumps({"key": key, "result": outcome.result, "protocol": outcome.protocol},
                          sort_keys=True, allow_nan=False)
        try:
            dest.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as fh:
                    fh.write(text)
                os.replace(tmp, dest)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
        except OSError:
            return False
        return True
