"""Every option a user-facing text names exists: in the messages and hints of the library and the CLI
(string literals), in the ``{name}`` remedies the CLI spells as options, and in each command's --help."""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import click
import numpy as np
from click.testing import CliRunner

import mavtool
from mavtool.cli import COMMANDS, cli

OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*[a-z0-9]")
#: a ``{name}`` remedy in a library text (spelt as the running command's option, or dropped)
REMEDY = re.compile(r"(?<![{\w])\{([a-z_][a-z0-9_]*)\}(?!\})")
#: options of other programs that the package's texts mention
FOREIGN = {"--rpe-unit-foreign-placeholder"}
#: names in braces that are the spelling machinery's own placeholders, not remedies
MACHINERY = {"name", "param"}
ROOT = Path(mavtool.__file__).parent


@functools.cache
def _commands() -> list[tuple[str, click.Command]]:
    """(path, command) of every command and subcommand of ``mavtool``."""
    ctx = click.Context(cli)
    stack = [(name, c) for name in COMMANDS if (c := cli.get_command(ctx, name)) is not None]
    out = []
    while stack:
        path, c = stack.pop()
        out.append((path, c))
        if isinstance(c, click.Group):
            stack.extend((f"{path} {n}", sub) for n, sub in c.commands.items())
    return out


def _options(c: click.Command) -> set[str]:
    return {o for p in c.params if isinstance(p, click.Option) for o in p.opts + p.secondary_opts if o.startswith("--")}


def _all_options() -> set[str]:
    opts: set[str] = {"--help", "--version", "--debug"}
    for _, c in _commands():
        opts |= _options(c)
    return opts


def _param_names() -> set[str]:
    """The parameter names of all options (what a ``{name}`` remedy must be to be spelt)."""
    return {p.name for _, c in _commands() for p in c.params if isinstance(p, click.Option) and p.name}


@functools.cache
def _literals() -> list[tuple[str, int, str]]:
    """(file, line, text) of the string literals of the package (messages and hints, not docstrings)."""
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docstrings = {
            id(node.body[0].value)
            for node in ast.walk(tree)
            if isinstance(node, ast.Module | ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
            and node.body and isinstance(node.body[0], ast.Expr) and isinstance(node.body[0].value, ast.Constant)
        }
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
                found.append((str(path.relative_to(ROOT)), node.lineno, node.value))
    return found


@functools.cache
def _param_keywords() -> list[tuple[str, int, str]]:
    """(file, line, value) of ``param="..."`` keyword arguments: the remedy a topic picker names."""
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call):
                found += [(str(path.relative_to(ROOT)), node.lineno, kw.value.value) for kw in node.keywords
                          if kw.arg == "param" and isinstance(kw.value, ast.Constant) and isinstance(kw.value.value, str)]
    return found


def test_every_named_option_exists() -> None:
    have = _all_options()
    missing = {}
    for where, line, text in _literals():
        for opt in OPTION.findall(text):
            if opt not in have and opt not in FOREIGN:
                missing.setdefault(opt, []).append(f"{where}:{line}")
    assert not missing, f"messages name options that no command has: {missing}"


def test_commands_name_their_own_options() -> None:
    """A literal in a command module names an option of a command defined in that module."""
    own: dict[str, set[str]] = {}
    for _, c in _commands():
        if c.callback is not None:
            own.setdefault(c.callback.__module__, {"--help", "--debug", "--version"}).update(_options(c))
    wrong = []
    for where, line, text in _literals():
        module = "mavtool." + where.removesuffix(".py").replace("/", ".")
        if module in own:
            wrong += [f"{where}:{line}: {opt}" for opt in OPTION.findall(text) if opt not in own[module] and opt not in FOREIGN]
    assert not wrong, f"command modules name options their commands lack: {wrong}"


def test_every_remedy_can_be_spelt() -> None:
    """Each ``{name}`` remedy and each topic picker's ``param`` is the parameter of some command's option
    (else no command line ever shows it)."""
    names = _param_names()
    bad = [f"{w}:{ln}: {{{n}}}" for w, ln, text in _literals() for n in REMEDY.findall(text) if n not in names | MACHINERY]
    bad += [f"{w}:{ln}: param={v!r}" for w, ln, v in _param_keywords() if v not in names]
    assert not bad, f"remedies no command can spell: {bad}"


def test_help_texts_name_options_of_their_command() -> None:
    """An option in a command's --help is its own, or follows the name of the command that has it
    ("as in plan sim --perception depth")."""
    cmds = _commands()
    by_name = {path.split()[-1]: _options(c) for path, c in cmds}
    wrong = []
    for path, c in cmds:
        mine = _options(c) | {"--help"}
        texts = [c.help or ""] + [p.help or "" for p in c.params if isinstance(p, click.Option)]
        for text in texts:
            for m in OPTION.finditer(text):
                if m.group() in mine:
                    continue
                before = text[: m.start()].split()
                if not (before and m.group() in by_name.get(before[-1], set())):
                    wrong.append(f"{path}: {m.group()}")
    assert not wrong, f"--help texts name options of other commands: {wrong}"


def test_replay_without_depth_says_what_the_log_lacks(tmp_path: Path) -> None:
    """``plan replay`` on a log without any image topic says what the log lacks and names only its own options."""
    from mavtool.io import rosmsg as rm
    from mavtool.io.writer import LogWriter

    log = tmp_path / "no_depth.mcap"
    t_ns = 1_700_000_000_000_000_000 + np.arange(50, dtype=np.int64) * 10_000_000
    with LogWriter(log) as w:
        w.add_topic("/bebop/pose", "geometry_msgs/msg/PoseStamped")
        w.write_fixed_batch("/bebop/pose", t_ns, t_ns, "world", rm.pose_values(np.broadcast_to(np.eye(4), (50, 4, 4)).copy()))
    r = CliRunner().invoke(cli, ["plan", "replay", str(log), "--no-jit"])
    assert r.exit_code == 3, r.output
    replay = dict(_commands())["plan replay"]
    assert set(OPTION.findall(r.stderr)) <= _options(replay)
    assert "the log has no topic of type sensor_msgs/msg/CompressedImage or sensor_msgs/msg/Image" in r.stderr
