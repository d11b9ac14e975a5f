"""The CLI's last safety net: exit codes for every kind of error, one line, --debug for tracebacks."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from mavtool.cli import LazyGroup, split_debug
from mavtool.errors import (
    EXIT_BAD_INPUT,
    EXIT_GATE,
    EXIT_INTERNAL,
    EXIT_TERMINATED,
    EXIT_USAGE,
    BadInput,
    GateFailed,
    ParamError,
    Terminated,
    UsageError,
)
from mavtool.io.output import write_json


def _group(exc: BaseException, out: Path | None = None) -> click.Group:
    """A group like mavtool's with one command that writes ``out`` and then raises ``exc``."""

    @click.group(cls=LazyGroup)
    def g() -> None:
        pass

    @g.command("run")
    @click.option("--rpe-delta", type=float)
    def run(rpe_delta: float | None) -> None:
        if out is not None:
            write_json(out, {"done": True})
        raise exc

    return g


@pytest.mark.parametrize(
    ("exc", "code", "head"),
    [
        (BadInput("log.mcap", "truncated chunk", "/imu"), EXIT_BAD_INPUT, "mavtool: error: log.mcap: /imu: truncated chunk"),
        (UsageError("--json x would overwrite the input x"), EXIT_USAGE, "mavtool: usage error: --json x"),
        (ParamError("rpe_delta", float("nan"), "must be > 0"), EXIT_USAGE, "mavtool: usage error: rpe_delta = nan: must be > 0 (option --rpe-delta)"),
        (ParamError("detect.t_h", -1, "must be > 0", "cfg.yaml"), EXIT_USAGE, "mavtool: usage error: cfg.yaml: detect.t_h = -1"),
        (GateFailed("ATE 0.4 m > 0.3 m"), EXIT_GATE, "mavtool: gate failed: ATE"),
        (Terminated(), EXIT_TERMINATED, "mavtool: terminated"),
        (ZeroDivisionError("division by zero"), EXIT_INTERNAL, "mavtool: internal error: ZeroDivisionError: division by zero; rerun with --debug"),
        (MemoryError(), EXIT_BAD_INPUT, "mavtool: error: out of memory"),
    ],
)
def test_errors_map_to_exit_codes_with_one_line(exc: BaseException, code: int, head: str, tmp_path: Path) -> None:
    out = tmp_path / "out.json"
    res = CliRunner().invoke(_group(exc, out), ["run"])
    assert res.exit_code == code
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(head), res.stderr
    assert "Traceback" not in res.output
    # a failed gate keeps the complete results; every other stop leaves nothing behind
    assert {p.name for p in tmp_path.iterdir()} == ({"out.json"} if code == EXIT_GATE else set())


def test_multi_line_messages_become_one_line() -> None:
    res = CliRunner().invoke(_group(BadInput("x", "first\nsecond")), ["run"])
    assert res.stderr.strip() == "mavtool: error: x: first second"


def test_debug_shows_the_traceback() -> None:
    from mavtool import cli as cli_module

    cli_module.DEBUG["on"] = True
    try:
        res = CliRunner().invoke(_group(KeyError("k")), ["run"])
    finally:
        cli_module.DEBUG["on"] = False
    assert res.exit_code == EXIT_INTERNAL
    assert "Traceback" in res.stderr and "KeyError" in res.stderr
    assert "rerun with --debug" not in res.stderr


def test_debug_flag_anywhere_on_the_line() -> None:
    assert split_debug(["info", "x.mcap", "--debug"]) == (["info", "x.mcap"], True)
    assert split_debug(["--debug", "info"]) == (["info"], True)
    assert split_debug(["vio-eval", "--", "--debug"]) == (["vio-eval", "--", "--debug"], False)


def test_internal_error_through_the_entry_point() -> None:
    script = textwrap.dedent(
        """
        import sys
        from mavtool.cli import cli, main

        @cli.command("boom")
        def boom() -> None:
            {}["missing"]

        sys.argv = ["mavtool", "boom"] + sys.argv[1:]
        main()
        """
    )
    plain = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert plain.returncode == EXIT_INTERNAL
    assert plain.stderr.strip().splitlines() == [
        "mavtool: internal error: KeyError: 'missing'; rerun with --debug for the traceback"
    ]
    debug = subprocess.run([sys.executable, "-c", script, "--debug"], capture_output=True, text=True, timeout=60)
    assert debug.returncode == EXIT_INTERNAL and "Traceback (most recent call last)" in debug.stderr


def test_sigterm_exits_143_and_removes_what_was_written(tmp_path: Path) -> None:
    script = textwrap.dedent(
        """
        import sys, time
        import click
        from mavtool.cli import cli, main
        from mavtool.io.output import atomic_write

        @cli.command("slow")
        @click.argument("out")
        def slow(out: str) -> None:
            with atomic_write(out) as fh:
                fh.write("partial")
                print("started", flush=True)
                time.sleep(30)

        sys.argv = ["mavtool", "slow", sys.argv[1]]
        main()
        """
    )
    out = tmp_path / "out.txt"
    proc = subprocess.Popen([sys.executable, "-c", script, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "started"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == EXIT_TERMINATED
    assert err.strip().splitlines() == ["mavtool: terminated"]
    assert list(tmp_path.iterdir()) == []


def test_an_error_caused_by_an_interruption_is_an_interruption() -> None:
    # casadi's numpy conversion turns a Ctrl-C into "SystemError: ... returned a result with an exception set"
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("<function DM.__array__> returned a result with an exception set") from ki
    except SystemError as exc:
        wrapped = exc
    res = CliRunner().invoke(_group(wrapped), ["run"])
    assert res.exit_code == 130 and res.stderr.strip() == "mavtool: interrupted"



def test_a_closed_output_pipe_stops_quietly(tmp_path: Path) -> None:
    out = tmp_path / "out.json"
    res = CliRunner().invoke(_group(BrokenPipeError(32, "Broken pipe"), out), ["run"])
    assert res.exit_code == 141 and "internal error" not in res.stderr
    assert list(tmp_path.iterdir()) == []


def test_bad_input_hints_are_spelt_as_the_leaf_commands_options() -> None:
    """A library hint names a keyword argument; the nested command that has it as an option
    spells it as its flag, one without such an option drops the hint."""
    from click.testing import CliRunner

    from mavtool.cli import LazyGroup
    from mavtool.errors import BadInput

    @click.group(cls=LazyGroup)
    def root() -> None:
        pass

    @root.group()
    def grp() -> None:
        pass

    @grp.command()
    @click.option("--depth-topic")
    def has(depth_topic: str | None) -> None:
        raise BadInput("x.mcap", "no depth image topic", hint="give {depth_topic}")

    @grp.command()
    def lacks() -> None:
        raise BadInput("x.mcap", "no depth image topic", hint="give {depth_topic}")

    r = CliRunner().invoke(root, ["grp", "has"])
    assert (r.exit_code, r.output.strip()) == (3, "mavtool: error: x.mcap: no depth image topic; give --depth-topic")
    r = CliRunner().invoke(root, ["grp", "lacks"])
    assert (r.exit_code, r.output.strip()) == (3, "mavtool: error: x.mcap: no depth image topic")
