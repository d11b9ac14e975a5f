"""Errors that map to the command-line exit codes.

Exit codes of every command: 0 done, 1 a result failed a gate the user set,
2 usage error (click's own, :class:`UsageError`, :class:`ParamError`), 3 bad input,
4 internal error (a bug), 130 interrupted with Ctrl-C (128 + SIGINT, the shell's
convention) and 143 terminated by SIGTERM (128 + 15), so that an interrupted run never
reads as a failed gate.
"""

from __future__ import annotations

import re
import string
from collections.abc import Callable
from os import PathLike
from typing import Any

EXIT_OK = 0
EXIT_GATE = 1
EXIT_USAGE = 2
EXIT_BAD_INPUT = 3
EXIT_INTERNAL = 4
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


_NAME = re.compile(r"\{([a-z_][a-z0-9_]*)\}")


def spell_names(text: str, spell: Callable[[str], str | None]) -> str:
    """``text`` with each ``{name}`` (a library parameter, as in a hint) spelt by ``spell``; a name
    it cannot spell (None) stays as the bare parameter name. Warnings name their remedies this way
    so that each command shows its own option (``--rpe-delta``) or the key of its config file."""
    return _NAME.sub(lambda m: spell(m.group(1)) or m.group(1), text)


class BadInput(Exception):
    """Bad input data: a truncated or corrupt log, a missing topic, NaN, time going backwards...

    The message is one line naming the file, the topic (when there is one) and the problem.
    ``hint`` is an optional remedy written with the library's parameter names in braces
    (``"give {depth_topic}"``): a library caller reads ``depth_topic=``, the command line
    spells each name as its own option (``--depth-topic``) and drops a hint that names a
    parameter the command has no option for (:meth:`render`).
    """

    def __init__(
        self, path: str | PathLike[str] | None, problem: str, topic: str | None = None, hint: str | None = None
    ) -> None:
        self.path = None if path is None else str(path)
        self.topic = topic
        self.problem = problem
        self.hint = hint
        super().__init__(self.render(lambda name: f"{name}="))

    def render(self, spell: Callable[[str], str | None]) -> str:
        """The one-line message, each ``{name}`` of the hint spelt by ``spell`` (None: no such option)."""
        parts = [p for p in (self.path, self.topic) if p]
        text = ": ".join([*parts, self.problem])
        if self.hint:
            names = [f for _, f, _, _ in string.Formatter().parse(self.hint) if f]
            spelt = {n: spell(n) for n in names}
            if all(v is not None for v in spelt.values()):
                text += "; " + self.hint.format(**spelt)
        return text

    def __reduce__(self) -> tuple[type[BadInput], tuple[str | None, str, str | None, str | None]]:
        """Pickles with its fields (a reader process hands its errors over pickled)."""
        return (type(self), (self.path, self.problem, self.topic, self.hint))


class UsageError(Exception):
    """The command was asked for something it cannot do (exit code 2): a one-line message."""


def _short(value: Any) -> str:
    """A bounded repr (an aliased YAML structure may be huge once spelt out)."""
    import reprlib

    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxtuple, r.maxdict, r.maxstring, r.maxother = 2, 4, 4, 4, 40, 40
    r.maxlong = 40
    try:
        text = r.repr(value)
    except Exception:
        text = f"<{type(value).__name__}>"
    return text if len(text) <= 60 else text[:57] + "..."


class ParamError(UsageError, ValueError):
    """A parameter outside what is allowed (exit code 2), naming the key, the value and the rule.

    ``key`` is the dotted name of the parameter (``detect.t_h``); ``source`` where the value
    came from (a YAML file, ``--set``, a flag), when known.
    """

    def __init__(self, key: str, value: Any, allowed: str, source: str | None = None) -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        self.source = source
        head = f"{source}: " if source else ""
        super().__init__(f"{head}{key} = {_short(value)}: {allowed}")

    def within(self, prefix: str | None = None, source: str | None = None) -> ParamError:
        """The same error with the key under ``prefix`` (a YAML section) and its ``source``."""
        key = f"{prefix}.{self.key}" if prefix else self.key
        return ParamError(key, self.value, self.allowed, source or self.source)

    def __reduce__(self) -> tuple[type[ParamError], tuple[str, Any, str, str | None]]:
        return (type(self), (self.key, self.value, self.allowed, self.source))


class GateFailed(Exception):
    """A computed result failed a threshold the user set (exit code 1)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived (exit code 143). A KeyboardInterrupt, so every clean-up path runs."""
