"""Ctrl-C: one line and exit code 130 (128 + SIGINT), never click's "Aborted!" with 1,
which would read as a failed gate."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from click.testing import CliRunner

from mavtool.cli import cli
from mavtool.errors import EXIT_GATE, EXIT_INTERRUPTED
from tests.io.test_log_synthetic import _records, write_log


def test_interrupt_inside_a_command_exits_130(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mavtool.io.log_info

    path = write_log(tmp_path / "log", "mcap-ros2", _records("mcap-ros2"))

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(mavtool.io.log_info, "log_summary", interrupted)
    res = CliRunner().invoke(cli, ["info", str(path)])
    assert res.exit_code == EXIT_INTERRUPTED != EXIT_GATE
    assert "mavtool: interrupted" in res.output and "Aborted!" not in res.output


def test_sigint_to_a_running_command_exits_130() -> None:
    # a command that sends itself SIGINT while it runs, through the real entry point
    script = textwrap.dedent(
        """
        import os, signal, time
        from mavtool.cli import cli, main

        @cli.command("self-interrupt")
        def self_interrupt() -> None:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(10)

        import sys
        sys.argv = ["mavtool", "self-interrupt"]
        main()
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert proc.returncode == EXIT_INTERRUPTED, proc.stderr
    assert proc.stderr.strip().splitlines() == ["mavtool: interrupted"]
