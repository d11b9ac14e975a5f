"""Ctrl-C and SIGTERM around casadi calls: raised after the call, never swallowed or mistaken.

casadi polls Python's signal handlers (``PyErr_CheckSignals``) while it evaluates functions
and solves, and catches the exception the handler raises there. What comes out depends on
where the signal lands (seen with casadi 3.6/3.7, fatrop and ipopt):

- a fatrop solve prints ``KeyboardInterrupt`` on stderr and returns a *successful* result
  (``return_status`` 0, ``unified_return_status`` ``SOLVER_RET_SUCCESS``);
- an ipopt solve prints ``WARNING("KeyboardInterruptException")`` and returns
  ``return_status`` ``NonIpopt_Exception_Thrown`` (``SOLVER_RET_UNKNOWN``): a failed solve
  that the planner would answer with its fallback;
- a plain function call raises ``NotImplementedError`` ("Wrong number or type of
  arguments"), from the argument conversion, or ``RuntimeError`` naming the interruption.

Neither status can be told from an ordinary result, so :func:`held_signals` watches the
signals themselves: in the main thread it wraps the SIGINT and SIGTERM handlers in place
(the CLI's :mod:`mavtool.interrupt` handlers, or Python's default for Ctrl-C) with one that
records the signal, and when the call returns or fails it hands a recorded signal to the
handler again, outside casadi, where its exception (KeyboardInterrupt, or
:class:`~mavtool.errors.Terminated` for SIGTERM under the CLI) propagates. It then calls
:func:`mavtool.interrupt.check` (a signal the CLI recorded before the wrapper was in place)
and looks for casadi's own words for an interruption in the error or in what casadi wrote
on stderr. casadi's stderr output of the call is held back and written after it, unless
the call was interrupted (then it is only the interruption's noise).
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import Any

from mavtool import interrupt

#: words casadi uses for an interruption (in an exception or on stderr)
INTERRUPT_WORDS = ("KeyboardInterrupt", "user interrupt", "interrupted by user", "User interruption")

Handler = Callable[[int, FrameType | None], Any]


def mentions_interrupt(text: str) -> bool:
    """True when ``text`` (an error of casadi, or its stderr) reports an interruption."""
    low = text.lower()
    return any(w.lower() in low for w in INTERRUPT_WORDS)


def _wrap(got: list[int]) -> dict[int, Handler]:
    """Install recording handlers in front of the callable SIGINT/SIGTERM handlers; the previous ones."""
    saved: dict[int, Handler] = {}
    if threading.current_thread() is not threading.main_thread():
        return saved  # signals are only delivered to the main thread
    for signum in (signal.SIGINT, signal.SIGTERM):
        prev = signal.getsignal(signum)
        if not callable(prev):
            continue  # SIG_DFL / SIG_IGN: the process dies or ignores it, casadi never sees it

        def record(num: int, frame: FrameType | None, prev: Handler = prev) -> None:
            got.append(num)
            prev(num, frame)

        saved[signum] = prev
        signal.signal(signum, record)
    return saved


def _redeliver(got: list[int], saved: dict[int, Handler]) -> None:
    """Call the handler that was in place for the last recorded signal, now outside casadi.

    The CLI's handlers and Python's default one raise; a handler that returns (a caller
    that chose to ignore the signal) is respected.
    """
    signum = got[-1]
    saved[signum](signum, None)


@contextlib.contextmanager
def held_signals(capture_stderr: bool = True) -> Iterator[None]:
    """Run casadi code; a SIGINT or SIGTERM that arrives inside is raised when it returns.

    ``capture_stderr``: hold casadi's stderr output back until the call is over (dropped
    when it was interrupted). Turn it off around long builds that print progress.
    """
    got: list[int] = []
    saved = _wrap(got)
    sink = io.StringIO()
    try:
        with contextlib.redirect_stderr(sink) if capture_stderr else contextlib.nullcontext():
            yield
    except BaseException as exc:
        _restore(saved)
        if got:
            _redeliver(got, saved)
        interrupt.check()
        if not got:
            if isinstance(exc, RuntimeError | NotImplementedError) and mentions_interrupt(str(exc)):
                raise KeyboardInterrupt() from exc
            sys.stderr.write(sink.getvalue())
        raise
    _restore(saved)
    if got:  # raised by the handler in place; one that ignores the signal is respected
        _redeliver(got, saved)
    interrupt.check()  # a signal the CLI recorded while casadi held it
    text = sink.getvalue()
    if not got:
        if mentions_interrupt(text):  # casadi's own report of an interruption we did not see
            raise KeyboardInterrupt()
        sys.stderr.write(text)


def _restore(saved: dict[int, Handler]) -> None:
    for signum, prev in saved.items():
        signal.signal(signum, prev)


def run_in_child(work: Callable[[], int], workdir: Path) -> int:
    """``work()`` in a forked child (its own session, ``workdir`` as its current folder); its exit code.

    For casadi's JIT build: its shell compiler runs gcc through ``system()``, which ignores
    SIGINT in the caller while gcc runs, so a Ctrl-C during the build would be lost (or,
    from a terminal, would kill gcc and look like a missing compiler). Here the parent waits
    in Python, where Ctrl-C and SIGTERM raise as usual; the child's whole session (gcc with
    it) is then killed, and the temporary files the build left in ``workdir`` are the
    caller's to remove. Without ``fork`` (not POSIX) ``work`` runs in this process.
    """
    if not hasattr(os, "fork"):
        here = os.getcwd()
        os.chdir(workdir)
        try:
            return work()
        finally:
            os.chdir(here)
    pid = os.fork()
    if pid == 0:  # the child: never returns into the caller's code
        code = 1
        try:
            os.setsid()
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.chdir(workdir)
            code = work()
        except BaseException:
            code = 1
        finally:
            os._exit(code)
    try:
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return os.waitstatus_to_exitcode(status)
            time.sleep(0.05)
    except BaseException:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(pid, signal.SIGKILL)
        with contextlib.suppress(ChildProcessError):
            os.waitpid(pid, 0)
        raise
