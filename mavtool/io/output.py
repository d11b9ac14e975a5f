"""Writing results: atomic files, one transaction per command, inputs protected, JSON with stable keys.

Outputs are written to a temporary file in the destination folder and renamed into place,
so a reader never sees a half-written file. Inside an :func:`output_transaction` (the CLI
opens one around every command) the renames wait until the command has finished, so that
a command's set of outputs is complete or absent: an error, Ctrl-C or SIGTERM removes the
temporary files and the folders the command created, and renames nothing.

:func:`guard_outputs` runs before any work: it refuses an output that would replace or
write into an input (the same file, the same inode, a log's folder, an input's sidecar)
and checks that every output can be written (an unwritable or read-only place, a file
where a folder is needed, or the reverse).
"""

from __future__ import annotations

import contextvars
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Literal

import numpy as np

from mavtool.errors import BadInput, UsageError
from mavtool.io.truth import SIDECAR_SUFFIX

#: file names that belong to an input log of the same name (``LOG`` + suffix)
SIDECAR_SUFFIXES: tuple[str, ...] = (SIDECAR_SUFFIX,)

OutputKind = Literal["file", "dir", "log"]


def _umask_mode() -> int:
    """The mode a plain ``open()`` would give a new file (0o666 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _remove(p: Path) -> None:
    try:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        elif p.exists() or p.is_symlink():
            p.unlink()
    except OSError:
        pass


@dataclass
class Transaction:
    """Renames and clean-ups deferred to the end of a command (see :func:`output_transaction`)."""

    moves: list[tuple[Path, Path, Callable[[], None] | None]] = field(default_factory=list)
    temps: list[Path] = field(default_factory=list)
    made_dirs: list[Path] = field(default_factory=list)

    def add(self, tmp: Path, dest: Path, finish: Callable[[], None] | None = None) -> None:
        """Move ``tmp`` onto ``dest`` at commit (``finish`` does it when given)."""
        self.moves.append((tmp, dest, finish))

    def commit(self) -> None:
        for tmp, dest, finish in self.moves:
            if finish is not None:
                finish()
            else:
                os.replace(tmp, dest)
        self.moves.clear()
        self.temps.clear()
        self.made_dirs.clear()

    def rollback(self) -> None:
        for tmp, _dest, _finish in self.moves:
            _remove(tmp)
        for tmp in self.temps:
            _remove(tmp)
        for d in reversed(self.made_dirs):
            try:
                d.rmdir()  # only when empty: never a folder that holds anything else
            except OSError:
                pass
        self.moves.clear()
        self.temps.clear()
        self.made_dirs.clear()


_ACTIVE: contextvars.ContextVar[Transaction | None] = contextvars.ContextVar("mavtool_output_tx", default=None)


@contextmanager
def output_transaction(commit_on: tuple[type[BaseException], ...] = ()) -> Iterator[Transaction]:
    """Collect the outputs written inside; rename them all at the end, or remove them all on an error.

    Exceptions of the types ``commit_on`` (a failed gate: the results are complete) still commit.
    """
    tx = Transaction()
    token = _ACTIVE.set(tx)
    try:
        yield tx
    except commit_on:
        _ACTIVE.reset(token)
        tx.commit()
        raise
    except BaseException:
        _ACTIVE.reset(token)
        tx.rollback()
        raise
    else:
        _ACTIVE.reset(token)
        tx.commit()


def active_transaction() -> Transaction | None:
    return _ACTIVE.get()


def make_dirs(path: str | os.PathLike[str]) -> Path:
    """``mkdir -p``; the folders made inside a transaction are removed again (if empty) on rollback."""
    p = Path(path)
    missing = []
    q = p
    while not q.exists() and q != q.parent:
        missing.append(q)
        q = q.parent
    p.mkdir(parents=True, exist_ok=True)
    tx = _ACTIVE.get()
    if tx is not None:
        tx.made_dirs.extend(reversed(missing))
    return p


def register_temp(path: Path) -> None:
    """A temporary file or folder the active transaction removes if the command fails."""
    tx = _ACTIVE.get()
    if tx is not None:
        tx.temps.append(path)


def defer(tmp: Path, dest: Path, finish: Callable[[], None] | None = None) -> bool:
    """Hand the move ``tmp`` -> ``dest`` to the active transaction; False (do it now) without one."""
    tx = _ACTIVE.get()
    if tx is None:
        return False
    tx.add(tmp, dest, finish)
    return True


@contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success rename it onto ``path`` (at commit in a transaction)."""
    dest = Path(path)
    make_dirs(dest.parent)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    os.chmod(tmp, _umask_mode())  # mkstemp makes 0600 files; results are ordinary files
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
        if not defer(Path(tmp), dest):
            os.replace(tmp, dest)
    except BaseException:
        _remove(Path(tmp))
        raise


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` for writers that want a file name."""
    dest = Path(path)
    make_dirs(dest.parent)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=dest.suffix or ".tmp", dir=dest.parent)
    os.close(fd)
    os.chmod(tmp, _umask_mode())
    try:
        yield Path(tmp)
        if not defer(Path(tmp), dest):
            os.replace(tmp, dest)
    except BaseException:
        _remove(Path(tmp))
        raise


# -- guarding outputs ------------------------------------------------------------------------
@dataclass(frozen=True)
class Output:
    """One output of a command: the option that names it, its path and what it is.

    ``kind``: 'file', 'dir' (a folder the command writes files into, ``names`` when known)
    or 'log' (a log: a file, or a folder for ROS 2 bags, ``sidecars`` written beside it).
    """

    option: str
    path: str | os.PathLike[str] | None
    kind: OutputKind = "file"
    names: tuple[str, ...] = ()
    sidecars: tuple[str, ...] = ()
    folder: bool = False  # a 'log' that is a folder (ROS 2)


def _input_paths(inputs: Iterable[str | os.PathLike[str] | None]) -> list[Path]:
    out = []
    for p in inputs:
        if p is None:
            continue
        q = Path(p)
        if q.exists():
            out.append(q)
    return out


def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.abspath(a) == os.path.abspath(b)


def _inside(child: Path, parent: Path) -> bool:
    """``child`` is ``parent`` or lies under it (resolved, so links count)."""
    try:
        c = child.resolve(strict=False)
        p = parent.resolve(strict=False)
    except OSError:
        return False
    return c == p or p in c.parents


def _targets(out: Output) -> list[Path]:
    """The paths an output writes or replaces."""
    p = Path(out.path)  # type: ignore[arg-type]
    if out.kind == "dir":
        return [p / n for n in out.names]
    targets = [p]
    targets += [p.parent / (p.name + s) for s in out.sidecars]
    return targets


def protect_inputs(inputs: Iterable[str | os.PathLike[str] | None], outputs: Iterable[Output]) -> None:
    """UsageError (exit 2) if an output would replace, or write inside, an input."""
    ins = _input_paths(inputs)
    outs = [o for o in outputs if o.path is not None]
    seen: dict[str, str] = {}
    for o in outs:
        for t in _targets(o):
            key = os.path.abspath(t)
            if key in seen and seen[key] != o.option:
                raise UsageError(f"{o.option} {o.path} and {seen[key]} write the same file {t}")
            seen[key] = o.option
    for o in outs:
        p = Path(o.path)  # type: ignore[arg-type]
        for i in ins:
            sidecars = [i.parent / (i.name + s) for s in SIDECAR_SUFFIXES]
            for t in _targets(o):
                if _same(t, i) or (i.is_dir() and _inside(t, i)):
                    raise UsageError(f"{o.option} {o.path} would overwrite the input {i}; choose another output path")
                if any(_same(t, s) for s in sidecars):
                    raise UsageError(f"{o.option} {o.path} would overwrite {t}, which belongs to the input {i}")
            if o.kind == "dir" and _same(p, i) and not i.is_dir():
                raise UsageError(f"{o.option} {o.path} is the input {i}; it needs a folder")
            replaces_folder = o.kind == "log" and (o.folder or p.is_dir())
            if (replaces_folder or (o.kind == "dir" and _same(p, i))) and _inside(i, p):
                raise UsageError(f"{o.option} {o.path} would replace the folder holding the input {i}")


def check_writable(outputs: Iterable[Output]) -> None:
    """BadInput (exit 3) for an output that cannot be written: checked before any work starts."""
    for o in outputs:
        if o.path is None:
            continue
        p = Path(o.path)
        wants_dir = o.kind == "dir" or (o.kind == "log" and o.folder)
        if p.exists() or p.is_symlink():
            if not p.exists():
                raise BadInput(p, f"{o.option}: a broken symbolic link")
            if wants_dir and not p.is_dir():
                raise BadInput(p, f"{o.option}: is a file, a folder is needed here")
            if not wants_dir and p.is_dir():
                raise BadInput(p, f"{o.option}: is a folder, a file name is needed here")
        targets = [p] if o.kind != "dir" else [p / n for n in o.names] or [p / "x"]
        for t in targets + [p.parent / (p.name + s) for s in o.sidecars]:
            if t != p and t.exists() and t.is_dir():
                raise BadInput(t, f"{o.option}: is a folder where a file is written")
        base = p if wants_dir else p.parent
        q = base
        while not q.exists():
            if q.is_symlink():
                raise BadInput(q, f"{o.option}: a broken symbolic link")
            q = q.parent
        if not q.is_dir():
            raise BadInput(q, f"{o.option}: is a file, so {p} cannot be made inside it")
        _probe(q, o.option, p)


def _probe(folder: Path, option: str, dest: Path) -> None:
    """Create and remove a file in ``folder``: the only check that also holds for root and read-only mounts."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".mavtool-probe.", dir=folder)
    except OSError as exc:
        raise BadInput(dest, f"{option}: cannot write in {folder} ({exc.strerror or exc})") from exc
    os.close(fd)
    os.unlink(tmp)


def guard_outputs(inputs: Iterable[str | os.PathLike[str] | None], outputs: Iterable[Output]) -> None:
    """:func:`protect_inputs` then :func:`check_writable`: call before the work starts."""
    outs = list(outputs)
    protect_inputs(inputs, outs)
    check_writable(outs)


# -- JSON ----------------------------------------------------------------------------------------
def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays and dataclass-like values to JSON types; NaN/inf -> null."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        value = float(obj)
        return value if math.isfinite(value) else None
    return obj


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    with atomic_write(path) as fh:
        json.dump(to_jsonable(obj), fh, indent=2, allow_nan=False)
        fh.write("\n")
