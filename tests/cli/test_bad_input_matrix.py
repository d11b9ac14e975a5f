"""The bad-input matrix of issue 14 over every command (cases in :mod:`tests.cli.badinput_cases`).

Each case runs the CLI in-process (click's CliRunner, in a forked child so that a hang is
bounded and no state leaks between cases) and asserts: the exit code of the case; exactly one
non-empty line on stderr, starting with ``mavtool: `` (``mavtool: warning:`` lines besides only
where the case allows them); no traceback; every input byte-identical (sha256 before the
session and after the case); no new file or folder anywhere in the fixture folder or the work
folder (hidden temporaries and empty folders included).
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import time
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.cli.badinput_cases import (
    BASE,
    Case,
    all_cases,
    build_fixtures,
    expand,
    input_paths,
    listing,
    sha256_tree,
)

CASES = all_cases()
TIMEOUT_S = 30.0


@dataclass(frozen=True)
class Fixtures:
    root: Path
    hashes: dict[str, dict[str, str]]  # fixture path -> sha256_tree, taken once after building
    names: frozenset[str]  # listing of the fixture folder after building


@pytest.fixture(scope="session")
def fx(tmp_path_factory: pytest.TempPathFactory) -> Fixtures:
    root = tmp_path_factory.mktemp("badinput") / "fx"
    build_fixtures(root, CASES)
    _preimport()
    hashes = {str(p): sha256_tree(p) for p in root.iterdir()}
    for sub in ("bad", "c"):
        hashes.update({str(p): sha256_tree(p) for p in (root / sub).iterdir()})
    return Fixtures(root, hashes, frozenset(listing(root)))


def _preimport() -> None:
    """Import what the commands import lazily, once in the parent, so the forked children do not."""
    import importlib
    import pkgutil

    import mavtool

    for mod in pkgutil.walk_packages(mavtool.__path__, "mavtool."):
        try:
            importlib.import_module(mod.name)
        except Exception:
            pass
    import matplotlib

    matplotlib.use("Agg")


@dataclass(frozen=True)
class Outcome:
    code: int
    stdout: str
    stderr: str
    error: str  # an exception that escaped the CLI (with its traceback), or why the run failed


def run_cli(argv: list[str], cwd: Path, timeout: float = TIMEOUT_S) -> Outcome:
    """``CliRunner().invoke(cli, argv)`` in a forked child with ``cwd``; killed after ``timeout`` s."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child
        code = 0
        try:
            os.close(r)
            os.setpgrp()
            os.chdir(cwd)
            from click.testing import CliRunner

            from mavtool.cli import cli

            res = CliRunner().invoke(cli, argv)
            err = ""
            if res.exception is not None and not isinstance(res.exception, SystemExit):
                err = "".join(traceback.format_exception(*res.exc_info)) if res.exc_info else repr(res.exception)
            payload = pickle.dumps(Outcome(res.exit_code, res.stdout, res.stderr, err))
        except BaseException as exc:
            payload = pickle.dumps(Outcome(-1, "", "", f"runner failed: {exc!r}\n{traceback.format_exc()}"))
        try:
            with os.fdopen(w, "wb") as fh:
                fh.write(payload)
        finally:
            os._exit(code)
    os.close(w)
    chunks = []
    deadline = time.monotonic() + timeout
    with os.fdopen(r, "rb") as fh:
        while True:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([fh], [], [], max(left, 0))
            if not ready:
                try:
                    os.killpg(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                os.waitpid(pid, 0)
                return Outcome(-2, "", "", f"timed out after {timeout:g} s")
            data = os.read(fh.fileno(), 1 << 20)
            if not data:
                break
            chunks.append(data)
    os.waitpid(pid, 0)
    try:
        os.killpg(pid, signal.SIGKILL)  # reader processes the command may have left
    except (ProcessLookupError, PermissionError):
        pass
    if not chunks:
        return Outcome(-3, "", "", "the child died without an answer")
    out: Outcome = pickle.loads(b"".join(chunks))
    return out


def _prepare(case: Case, work: Path) -> None:
    work.mkdir(parents=True, exist_ok=True)
    for rel, data in case.setup:
        p = work / rel
        if data is None:
            p.mkdir(parents=True, exist_ok=True)
        else:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
        if rel == "ro":
            os.chmod(p, 0o555)


def check_case(case: Case, fx: Fixtures, work: Path) -> list[str]:
    """The problems of one run of ``case`` (empty: the case passes)."""
    _prepare(case, work)
    before_work = {p: sha256_tree(work / p) for p in listing(work) if (work / p).is_file()}
    argv = [expand(a, fx.root, work) for a in case.argv]
    out = run_cli(argv, work)
    problems: list[str] = []
    if out.error:
        problems.append(f"error: {out.error.strip()[-1500:]}")
    if out.code != case.code:
        problems.append(f"exit code {out.code}, expected {case.code}")
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if not (case.warnings and ln.startswith("mavtool: warning:"))]
    if len(errors) != 1 or not errors[0].startswith("mavtool: "):
        problems.append(f"stderr is not one 'mavtool: ' line: {out.stderr.strip()[:600]!r}")
    for text in case.mentions:
        if errors and expand(text, fx.root, work) not in errors[-1]:
            problems.append(f"the error line does not name {expand(text, fx.root, work)!r}")
    if "Traceback" in out.stderr or "Traceback" in out.stdout:
        problems.append("a traceback was printed")
    for p in input_paths(argv, fx.root):
        key = str(p)
        if key in fx.hashes and sha256_tree(p) != fx.hashes[key]:
            problems.append(f"input changed: {p}")
    now = listing(fx.root)
    if now != fx.names:
        problems.append(f"fixture folder changed: new {sorted(now - fx.names)[:5]}, gone {sorted(fx.names - now)[:5]}")
    made = listing(work) - set(listing_setup(case))
    if made:
        problems.append(f"left in the work folder: {sorted(made)[:5]}")
    for rel, h in before_work.items():
        if not (work / rel).is_file() or sha256_tree(work / rel) != h:
            problems.append(f"pre-existing {rel} in the work folder changed")
    if problems:
        problems.insert(0, f"stderr: {out.stderr.strip()[:400]!r}")
    return problems


def listing_setup(case: Case) -> list[str]:
    out = []
    for rel, _data in case.setup:
        parts = Path(rel).parts
        out += [str(Path(*parts[: i + 1])) for i in range(len(parts))]
    return out


def _restore(fx: Fixtures) -> None:
    """Remove what a failing case left in the fixture folder, so that later cases are judged alone."""
    import shutil

    for rel in sorted(listing(fx.root) - fx.names, key=len, reverse=True):
        p = fx.root / rel
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        elif os.path.lexists(p):
            p.unlink()


def test_case_table_is_large_and_distinct() -> None:
    """At least 500 cases, unique ids, no command line twice, every command covered."""
    assert len(CASES) >= 500
    assert len({c.id for c in CASES}) == len(CASES)
    assert len({(c.argv, c.setup) for c in CASES}) == len(CASES)
    assert all(c.code in (2, 3) for c in CASES)
    heads = Counter(c.argv[0] if c.argv[0] != "plan" else " ".join(c.argv[:2]) for c in CASES)
    for cmd in ("info", "vio-eval", "synth", "allan", "detect", "plan sim", "plan replay", "calib-mocap", "sysid"):
        assert heads[cmd] >= 10, cmd
    synth_scenarios = {c.argv[1] for c in CASES if c.argv[0] == "synth" and len(c.argv) > 1}
    assert {"vio-lab", "static-obstacles", "pedestrians", "imu-static", "calib-mocap", "sysid"} <= synth_scenarios


@pytest.mark.parametrize("name", sorted(k for k in BASE if k != "plan-sim"))
def test_baseline_runs(name: str, fx: Fixtures, tmp_path: Path) -> None:
    """The valid command line each bad case changes one thing of succeeds (so the cases test that one thing)."""
    argv = [expand(a, fx.root, tmp_path) for a in BASE[name]]
    out = run_cli(argv, tmp_path, timeout=120)
    assert out.code == 0 and not out.error, (out.code, out.stderr[-2000:], out.error[-2000:])


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input(case: Case, fx: Fixtures, tmp_path: Path) -> None:
    problems = check_case(case, fx, tmp_path / "w")
    if problems:
        _restore(fx)
    assert not problems, "\n".join(problems)
