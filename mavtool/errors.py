"""Errors that map to the command-line exit codes.

Exit codes of every command: 0 done, 1 a result failed a gate the user set,
2 usage error (click's own), 3 bad input; 130 (128 + SIGINT, the shell's convention)
interrupted with Ctrl-C, so that an interrupted run never reads as a failed gate.
"""

from __future__ import annotations

from os import PathLike

EXIT_OK = 0
EXIT_GATE = 1
EXIT_USAGE = 2
EXIT_BAD_INPUT = 3
EXIT_INTERRUPTED = 130


class BadInput(Exception):
    """Bad input data: a truncated or corrupt log, a missing topic, NaN, time going backwards...

    The message is one line naming the file, the topic (when there is one) and the problem.
    """

    def __init__(self, path: str | PathLike[str] | None, problem: str, topic: str | None = None) -> None:
        self.path = None if path is None else str(path)
        self.topic = topic
        self.problem = problem
        parts = [p for p in (self.path, topic) if p]
        super().__init__(": ".join([*parts, problem]))

    def __reduce__(self) -> tuple[type[BadInput], tuple[str | None, str, str | None]]:
        """Pickles with its fields (a reader process hands its errors over pickled)."""
        return (type(self), (self.path, self.problem, self.topic))


class GateFailed(Exception):
    """A computed result failed a threshold the user set (exit code 1)."""
