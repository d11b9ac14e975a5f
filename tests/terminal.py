"""Running ``mavtool`` in a subprocess whose stderr is a terminal (a pty), to interrupt it mid-run.

Progress bars are drawn only on a terminal; a test waits for the bar (the work has begun, the
signal handlers are set) before it sends a signal.
"""

from __future__ import annotations

import os
import pty
import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

#: the program as the installed ``mavtool`` script runs it
MAVTOOL = [sys.executable, "-c", "from mavtool.__main__ import main; main()"]


@dataclass
class OnTerminal:
    proc: subprocess.Popen[bytes]
    master: int
    written: bytearray = field(default_factory=bytearray)
    reader: threading.Thread | None = None

    def text(self) -> str:
        return self.written.decode("utf-8", "replace")

    def wait_for(self, ready: Callable[[str], bool], timeout: float = 300.0) -> bool:
        """Wait until ``ready(stderr so far)`` or the process ends; whether it got ready while running."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if ready(self.text()):
                return self.proc.poll() is None
            if self.proc.poll() is not None:
                return False
            time.sleep(0.01)
        return False

    def finish(self, timeout: float = 300.0) -> tuple[int, list[str]]:
        """Exit status and the lines of stderr (each bar redraw reduced to its last state)."""
        try:
            self.proc.wait(timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            if self.reader is not None:
                self.reader.join(10)
            os.close(self.master)
        return self.proc.returncode, message_lines(self.text())


def message_lines(text: str) -> list[str]:
    """Non-empty lines of terminal output, a line redrawn with carriage returns taken at its last state."""
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", text)
    out = []
    for line in text.replace("\r\n", "\n").split("\n"):
        last = line.split("\r")[-1].strip()
        if last:
            out.append(last)
    return out


def start(args: list[str], cwd: Path, env: dict[str, str] | None = None) -> OnTerminal:
    """``mavtool ARGS`` with stderr on a new pty, stdout discarded."""
    master, slave = pty.openpty()
    proc = subprocess.Popen([*MAVTOOL, *args], cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    run = OnTerminal(proc, master)

    def pump() -> None:  # read the terminal as it is written (a full pty would block the command)
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: every writer has closed the terminal
                return
            if not chunk:
                return
            run.written.extend(chunk)

    run.reader = threading.Thread(target=pump, daemon=True)
    run.reader.start()
    return run
