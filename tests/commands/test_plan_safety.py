"""``mavtool plan sim`` / ``plan replay`` on bad input, with protected inputs, and under signals (issue 14).

Every bad case asserts the exit code, one line on stderr, no traceback, the inputs
byte-identical and no file left behind. The signal tests run the real entry point in a
subprocess and send SIGINT / SIGTERM once the work has begun, several times each, so that a
signal swallowed inside a casadi solve (which happened in 6 of 8 tries) would show.
"""

from __future__ import annotations

import ast
import hashlib
import os
import re
import signal
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import click
import numpy as np
import pytest
from click.testing import CliRunner

import mavtool
from mavtool.cli import cli
from mavtool.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_USAGE, Terminated
from tests import terminal

REPO = Path(mavtool.__file__).resolve().parents[1]
OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*[a-z0-9]")


# -- helpers ------------------------------------------------------------------------------------
def _digest(paths: list[Path]) -> dict[str, str]:
    out = {}
    for p in paths:
        files = sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
        for f in files:
            out[str(f)] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _invoke(args: list[str]) -> Any:
    return CliRunner().invoke(cli, args)


def _lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.strip()]


def _assert_refused(args: list[str], code: int, folder: Path, inputs: list[Path], *, needle: str | None = None) -> str:
    """Run ``mavtool ARGS`` in-process: exit ``code`` with one message line, inputs and ``folder`` unchanged."""
    before, listing = _digest(inputs), _listing(folder)
    r = _invoke(args)
    assert r.exit_code == code, (r.exit_code, r.output, r.stderr)
    assert "Traceback" not in r.output + r.stderr
    if code == EXIT_USAGE and "Usage:" in r.stderr:  # click's own: usage, hint, then one "Error:" line
        msg = [ln for ln in _lines(r.stderr) if ln.startswith("Error:")]
        assert len(msg) == 1, r.stderr
    else:
        msg = _lines(r.stderr)
        assert len(msg) == 1 and msg[0].startswith("mavtool: "), r.stderr
    assert "internal error" not in r.stderr
    assert _digest(inputs) == before
    assert _listing(folder) == listing, "files were left behind"
    if needle is not None:
        assert needle in msg[0], msg[0]
    return msg[0]


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A pedestrian log with depth frames and camera poses, and an IMU-only log (no depth)."""
    from mavtool.sim.generate import SynthOptions, synthesize
    from mavtool.sim.scenarios import get_scenario

    d = tmp_path_factory.mktemp("logs")
    ped = d / "ped.mcap"
    synthesize(get_scenario("pedestrians"), ped, SynthOptions(duration_s=2.0, depth_rate_hz=15, show_progress=False))
    imu = d / "imu.mcap"
    synthesize(get_scenario("imu-static"), imu, SynthOptions(duration_s=0.5, show_progress=False))
    return {"ped": ped, "imu": imu}


@pytest.fixture()
def work(tmp_path: Path) -> Path:
    (tmp_path / "plan.yaml").write_text("sim:\n  time_limit: 1.0\n")
    (tmp_path / "T_M_C.yaml").write_text("T_M_C: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n")
    return tmp_path


# -- parameters: the cases --------------------------------------------------------------
@pytest.mark.parametrize(
    ("yaml_text", "key"),
    [
        ("mpc:\n  n_steps: 0\n", "mpc.n_steps"),  # was IndexError
        ("mpc:\n  solver: bogus\n", "mpc.solver"),  # was ValueError: unknown solver 'bogus'
        ("mpc:\n  dt: -0.06\n", "mpc.dt"),  # hung: the solver spun on NaN
        ("model:\n  tau_phi: 0\n", "model.tau_phi"),  # hung
        ("model:\n  tau_vz: 1.0e-6\n", "mpc.dt"),  # as good as 0: RK4 diverges
        ("mpc:\n  delta: .nan\n", "mpc.delta"),
        ("mpc:\n  max_iter: many\n", "mpc.max_iter"),
        ("mpc:\n  dt: 2.0\n", "mpc.dt"),
        ("sim:\n  control_rate_hz: 0\n", "sim.control_rate_hz"),
        ("sim:\n  control_rate_hz: 1000\n  substeps: 100\n", "sim.time_limit"),  # 30 s of it: too large
        ("sim:\n  no_such_key: 1\n", "sim.no_such_key"),
    ],
)
def test_bad_parameters_are_usage_errors_naming_file_and_key(yaml_text: str, key: str, work: Path, logs: dict[str, Path]) -> None:
    params = work / "bad.yaml"
    params.write_text(yaml_text)
    for args in (["plan", "sim", "two-humans", "--no-jit"], ["plan", "replay", str(logs["ped"]), "--no-jit"]):
        if args[1] == "replay" and key == "sim.time_limit":
            continue  # the run size only matters to a simulation
        msg = _assert_refused([*args, "--params", str(params), "--json", str(work / "out.json")], EXIT_USAGE, work,
                              [params, logs["ped"]])
        assert msg.startswith(f"mavtool: usage error: {params}: {key}"), msg


def test_parameters_that_are_not_text_are_bad_input(work: Path) -> None:
    params = work / "bin.yaml"
    params.write_bytes(bytes(range(256)))
    _assert_refused(["plan", "sim", "forest", "--no-jit", "--params", str(params)], EXIT_BAD_INPUT, work, [params],
                    needle=str(params))


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--runs", "0"], "--runs"), (["--runs", "1001"], "--runs"), (["--runs", "two"], "--runs"),
        (["--seed", "-1"], "--seed"), (["--seed", "1.5"], "--seed"), (["--seed", str(2**64)], "--seed"),
    ],
)
def test_sim_number_options_are_range_checked(args: list[str], option: str, work: Path) -> None:
    msg = _assert_refused(["plan", "sim", "corridor", "--no-jit", *args], EXIT_USAGE, work, [work / "plan.yaml"])
    assert option in msg


def test_sim_refuses_more_runs_than_memory_holds(work: Path) -> None:
    params = work / "long.yaml"
    params.write_text("sim:\n  time_limit: 60\n")  # 60 s at 15 Hz x 4 substeps: 3601 samples a run
    msg = _assert_refused(["plan", "sim", "corridor", "--no-jit", "--params", str(params), "--runs", "1000"],
                          EXIT_USAGE, work, [params])
    assert "runs = 1000" in msg and f"at most {2_000_000 // 3601} runs" in msg


@pytest.mark.parametrize("goal", ["nan,0,1", "inf,0,1", "1,2", "1,2,3,4", "a,b,c", "1e300,0,1", "0,-20000,1", ""])
def test_replay_goal_is_three_finite_numbers_in_the_workspace(goal: str, work: Path, logs: dict[str, Path]) -> None:
    msg = _assert_refused(["plan", "replay", str(logs["ped"]), "--no-jit", "--goal", goal], EXIT_USAGE, work, [logs["ped"]])
    assert "--goal" in msg


# -- outputs never replace inputs -------------------------------------------------------------
def test_sim_outputs_never_replace_inputs(work: Path) -> None:
    params = work / "plan.yaml"
    base = ["plan", "sim", "two-humans", "--no-jit", "--params", str(params)]
    for extra in (["--json", str(params)], ["--mcap-out", str(params)], ["--out", str(params)],
                  ["--json", str(work / "same"), "--mcap-out", str(work / "same")]):
        _assert_refused([*base, *extra], EXIT_USAGE, work, [params])


def test_sim_outputs_that_cannot_be_written_fail_before_the_work(work: Path) -> None:
    params = work / "plan.yaml"
    (work / "a_folder").mkdir()
    (work / "a_file").write_text("x")
    base = ["plan", "sim", "two-humans", "--no-jit", "--params", str(params)]
    for extra in (["--json", str(work / "a_folder")], ["--mcap-out", str(work / "a_folder")], ["--out", str(work / "a_file")],
                  ["--mcap-out", str(work / "a_file" / "x.mcap")], ["--out", str(work / "a_file" / "plots")]):
        _assert_refused([*base, *extra], EXIT_BAD_INPUT, work, [params, work / "a_file"])


def test_replay_outputs_never_replace_inputs(work: Path, logs: dict[str, Path]) -> None:
    log = logs["ped"]
    params = work / "plan.yaml"
    marker = work / "T_M_C.yaml"
    sidecar = Path(str(log) + ".truth.json")
    inputs = [log, sidecar, params, marker]
    base = ["plan", "replay", str(log), "--no-jit", "--params", str(params), "--camera-in-marker", str(marker)]
    for extra in (["--json", str(log)], ["--mcap-out", str(log)], ["--json", str(sidecar)], ["--mcap-out", str(params)],
                  ["--json", str(marker)], ["--json", str(work / "x"), "--mcap-out", str(work / "x")]):
        _assert_refused([*base, *extra], EXIT_USAGE, work, inputs)
    # a trajectory file given as --pose is an input too
    traj = work / "traj.tum"
    traj.write_text("0 0 0 1 0 0 0 1\n")
    _assert_refused(["plan", "replay", str(log), "--no-jit", "--pose", str(traj), "--json", str(traj)], EXIT_USAGE, work,
                    [*inputs, traj])


def test_sim_writes_every_output_when_all_is_well(work: Path) -> None:
    from mavtool.plan.run_plots import PLOT_NAMES

    params = work / "plan.yaml"
    before = _digest([params])
    out = work / "plots"
    r = _invoke(["plan", "sim", "two-humans", "--no-jit", "--params", str(params), "--json", str(work / "r.json"),
                 "--mcap-out", str(work / "r.mcap"), "--out", str(out)])
    assert r.exit_code == 0, r.output + r.stderr
    assert _listing(out) == set(PLOT_NAMES)
    assert {"r.json", "r.mcap", "plan.yaml", "T_M_C.yaml"} <= _listing(work)
    assert not [n for n in _listing(work) if n.startswith(".") or "/." in n or n.endswith(".tmp")]
    assert _digest([params]) == before


# -- hints name options that exist ---------------------------------------------------------------
def _plan_commands() -> dict[str, click.Command]:
    from mavtool.commands.plan import plan

    return dict(plan.commands)


def _options(cmd: click.Command) -> set[str]:
    return {o for p in cmd.params if isinstance(p, click.Option) for o in (*p.opts, *p.secondary_opts)} | {"--help"}


def _messages(tree: ast.AST) -> Iterator[tuple[ast.AST, str]]:
    """(function or module node, string) for every string literal that is not a docstring or a click declaration."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
            skip.add(id(body[0].value))  # docstring
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in ("option", "argument"):
            skip.update(id(a) for a in node.args)  # the option's own names: not a message
    scopes: list[tuple[ast.AST, ast.AST]] = [(tree, tree)]
    while scopes:
        node, scope = scopes.pop()
        for child in ast.iter_child_nodes(node):
            inner = child if isinstance(child, ast.FunctionDef) else scope
            if isinstance(child, ast.Constant) and isinstance(child.value, str) and id(child) not in skip:
                yield scope, child.value
            scopes.append((child, inner))


def _imports(tree: ast.AST) -> set[str]:
    return {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module and n.module.startswith("mavtool.plan")}


def test_every_option_a_plan_message_names_exists_on_its_command() -> None:
    """Messages of commands/plan.py belong to the command whose function holds (or calls) them; a
    message of mavtool/plan/M.py to every plan command that imports M, directly or through other modules."""
    commands = _plan_commands()
    cmd_src = REPO / "mavtool" / "commands" / "plan.py"
    cmd_tree = ast.parse(cmd_src.read_text(encoding="utf-8"))
    funcs = {f.name: f for f in cmd_tree.body if isinstance(f, ast.FunctionDef)}
    # which command functions reach each helper of commands/plan.py, and each library module
    reach: dict[str, set[str]] = {name: set() for name in funcs}
    module_users: dict[str, set[str]] = {}
    plan_dir = REPO / "mavtool" / "plan"
    mod_imports = {f"mavtool.plan.{p.stem}": _imports(ast.parse(p.read_text(encoding="utf-8"))) for p in plan_dir.glob("*.py")}
    for cname in commands:
        fn = funcs[cname]
        called = {c.func.id for c in ast.walk(fn) if isinstance(c, ast.Call) and isinstance(c.func, ast.Name)}
        for h in called & set(funcs):
            reach[h].add(cname)
        reach[cname].add(cname)
        todo = list(_imports(fn) | set().union(*(_imports(funcs[h]) for h in called & set(funcs))))
        seen: set[str] = set()
        while todo:
            m = todo.pop()
            if m in seen:
                continue
            seen.add(m)
            todo += list(mod_imports.get(m, ()))
        for m in seen:
            module_users.setdefault(m, set()).add(cname)
    assert module_users["mavtool.plan.mpc"] == {"sim", "replay"}  # the walk found the solver under both
    problems = []
    for scope, text in _messages(cmd_tree):
        users = reach.get(getattr(scope, "name", ""), set(commands)) or set(commands)
        for opt in OPTION.findall(text):
            problems += [f"commands/plan.py: {opt!r} is no option of plan {c}" for c in users if opt not in _options(commands[c])]
    for path in sorted(plan_dir.glob("*.py")):
        users = module_users.get(f"mavtool.plan.{path.stem}", set(commands))
        for _scope, text in _messages(ast.parse(path.read_text(encoding="utf-8"))):
            for opt in OPTION.findall(text):
                problems += [f"plan/{path.name}: {opt!r} is no option of plan {c}" for c in users
                             if opt not in _options(commands[c])]
    assert not problems, problems


def test_the_static_check_sees_the_messages_it_should() -> None:
    tree = ast.parse("def sim():\n    raise X('give --nope')\n@click.option('--json')\ndef f():\n    'doc --x'\n")
    found = [(getattr(s, "name", None), t) for s, t in _messages(tree)]
    assert found == [("sim", "give --nope")]


def test_replay_without_depth_names_options_replay_has(work: Path, logs: dict[str, Path]) -> None:
    msg = _assert_refused(["plan", "replay", str(logs["imu"]), "--no-jit"], EXIT_BAD_INPUT, work, [logs["imu"]])
    named = OPTION.findall(msg)
    assert named, msg  # the hint says what to give
    assert set(named) <= _options(_plan_commands()["replay"]), msg


def test_replay_depth_topic_option_is_used(work: Path, logs: dict[str, Path]) -> None:
    msg = _assert_refused(["plan", "replay", str(logs["ped"]), "--no-jit", "--depth-topic", "/no/such/depth"],
                          EXIT_BAD_INPUT, work, [logs["ped"]])
    assert "/no/such/depth" in msg


# -- signals: casadi swallows them; the planner must not ---------------------------------------
class _Swallowing:
    """Stands in for the casadi solver: the signal arrives inside the call and is caught there, as casadi does."""

    def __init__(self, real: Any, signum: int | None, text: str = "", error: BaseException | None = None) -> None:
        self.real, self.signum, self.text, self.error = real, signum, text, error

    def __call__(self, **kw: Any) -> Any:
        if self.signum is not None:
            try:
                signal.raise_signal(self.signum)
                time.sleep(0)  # the Python handler runs here, inside the "solver"
            except KeyboardInterrupt:
                pass  # swallowed
        if self.text:
            sys.stderr.write(self.text)
        if self.error is not None:
            raise self.error
        return self.real(**kw)

    def stats(self) -> Any:
        return self.real.stats()


@pytest.fixture()
def planner() -> Iterator[Any]:
    from mavtool.plan.params import MpcParams
    from mavtool.plan.planner import CcMpcPlanner

    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    pl = CcMpcPlanner(MpcParams(n_steps=5))
    real = pl.mpc._solver
    yield pl
    pl.mpc._solver = real
    for s, h in handlers.items():
        signal.signal(s, h)
    from mavtool import interrupt

    interrupt.clear()


def _step(pl: Any) -> Any:
    x = np.zeros(9)
    x[2] = 1.0
    return pl.step(x, np.array([3.0, 0.0, 1.0]), [])


def test_ctrl_c_inside_a_solve_is_raised_not_a_failed_solve(planner: Any) -> None:
    planner.mpc._solver = _Swallowing(planner.mpc._solver, signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        _step(planner)
    assert planner.n_failures == 0
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back


def test_sigterm_inside_a_solve_under_the_cli_handlers_is_terminated(planner: Any) -> None:
    from mavtool import interrupt

    interrupt.install()
    planner.mpc._solver = _Swallowing(planner.mpc._solver, signal.SIGTERM)
    with pytest.raises(Terminated):
        _step(planner)
    assert planner.n_failures == 0


def test_a_caller_that_ignores_ctrl_c_is_respected(planner: Any) -> None:
    seen: list[int] = []
    signal.signal(signal.SIGINT, lambda num, frame: seen.append(num))
    planner.mpc._solver = _Swallowing(planner.mpc._solver, signal.SIGINT, text="KeyboardInterrupt\n")
    step = _step(planner)
    assert not step.fallback and seen == [signal.SIGINT, signal.SIGINT]  # inside casadi, then handed over again


def test_ipopt_style_interruption_without_a_signal_is_still_raised(planner: Any) -> None:
    # what ipopt reports: a warning on stderr and a failed status
    noise = 'CasADi - WARNING("KeyboardInterruptException") [ipopt_nlp.cpp:132]\n'
    planner.mpc._solver = _Swallowing(planner.mpc._solver, None, text=noise)
    with pytest.raises(KeyboardInterrupt):
        _step(planner)
    planner.mpc._solver = _Swallowing(planner.mpc._solver.real, None,
                                      error=NotImplementedError("Wrong number or type of arguments"))
    with pytest.raises(NotImplementedError):  # without a signal, an error stays what it is
        _step(planner)
    planner.mpc._solver = _Swallowing(planner.mpc._solver.real, signal.SIGINT,
                                      error=NotImplementedError("Wrong number or type of arguments"))
    with pytest.raises(KeyboardInterrupt):  # with one, it is the interruption
        _step(planner)


def test_ordinary_solver_output_still_reaches_stderr(planner: Any, capsys: pytest.CaptureFixture[str]) -> None:
    planner.mpc._solver = _Swallowing(planner.mpc._solver, None, text="casadi: a warning\n")
    step = _step(planner)
    assert not step.fallback
    assert "casadi: a warning" in capsys.readouterr().err


def test_an_interrupted_jit_cache_write_leaves_no_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mavtool.plan.jit_cache import save_cache_entry

    class Fn:
        def __init__(self, error: BaseException | None) -> None:
            self.error = error

        def save(self, name: str) -> None:
            Path(name).write_bytes(b"half a function")
            if self.error is not None:
                raise self.error

    entry = tmp_path / "cache" / "ccmpc_fatrop_x.casadi"
    with pytest.raises(KeyboardInterrupt):
        save_cache_entry(Fn(KeyboardInterrupt()), entry)
    assert _listing(tmp_path) == {"cache"}
    save_cache_entry(Fn(PermissionError(13, "Permission denied")), entry)  # a cache is optional
    assert _listing(tmp_path) == {"cache"} and "cannot cache" in capsys.readouterr().err
    save_cache_entry(Fn(None), entry)
    assert _listing(tmp_path) == {"cache", "cache/ccmpc_fatrop_x.casadi"} and entry.read_bytes() == b"half a function"


def _interrupt(args: list[str], signum: int, cwd: Path, delay: float, after: str) -> tuple[int, list[str]]:
    """Start ``mavtool ARGS`` (stderr on a terminal), wait for the progress label ``after`` (that work
    has begun), then ``delay`` s, then send ``signum``; the exit status and the stderr lines."""
    env = dict(os.environ, MPLBACKEND="Agg", XDG_CACHE_HOME=str(cwd / ".." / "cache"))
    run = terminal.start(args, cwd, env)
    assert run.wait_for(lambda text: after in text), run.text()
    time.sleep(delay)
    run.proc.send_signal(signum)
    return run.finish(timeout=600)


DELAYS = (0.0, 0.2, 0.45, 0.8)


@pytest.mark.parametrize(("signum", "code", "last"), [(signal.SIGINT, EXIT_INTERRUPTED, "mavtool: interrupted"),
                                                      (signal.SIGTERM, EXIT_TERMINATED, "mavtool: terminated")],
                         ids=["SIGINT", "SIGTERM"])
def test_plan_sim_stops_on_a_signal_with_nothing_written(signum: int, code: int, last: str, tmp_path: Path) -> None:
    work = tmp_path / "w"
    work.mkdir()
    args = ["plan", "sim", "two-humans", "--no-jit", "--json", "r.json", "--mcap-out", "r.mcap", "--out", "plots"]
    for delay in DELAYS:  # four tries: a swallowed signal (exit 0 with all outputs) would show
        rc, lines = _interrupt(args, signum, work, delay, "plan sim two-humans")
        assert rc == code, (delay, lines)
        assert lines[0].startswith("plan sim two-humans") and lines[1:] == [last], lines  # no casadi noise, no traceback
        assert _listing(work) == set(), f"left behind: {_listing(work)}"


@pytest.mark.parametrize(("signum", "code", "last"), [(signal.SIGINT, EXIT_INTERRUPTED, "mavtool: interrupted"),
                                                      (signal.SIGTERM, EXIT_TERMINATED, "mavtool: terminated")],
                         ids=["SIGINT", "SIGTERM"])
def test_plan_replay_stops_on_a_signal_with_nothing_written(signum: int, code: int, last: str, tmp_path: Path,
                                                            logs: dict[str, Path]) -> None:
    work = tmp_path / "w"
    work.mkdir()
    log = logs["ped"]
    before = _digest([log, Path(str(log) + ".truth.json")])
    args = ["plan", "replay", str(log), "--no-jit", "--json", "r.json", "--mcap-out", "r.mcap"]
    # while the log is read and the obstacles detected, then (mostly) inside the solves of the control steps
    for phase, delay in (("detect", 0.2), ("plan replay", 0.0), ("plan replay", 0.15), ("plan replay", 0.3)):
        rc, lines = _interrupt(args, signum, work, delay, phase)
        assert any(ln.startswith(phase) for ln in lines), (phase, lines)  # the signal came in that phase, not after the end
        assert rc == code, (phase, delay, lines)
        assert lines[-1] == last and not any("Traceback" in ln or "KeyboardInterrupt" in ln for ln in lines), lines
        assert _listing(work) == set(), f"left behind: {_listing(work)}"
    assert _digest([log, Path(str(log) + ".truth.json")]) == before
