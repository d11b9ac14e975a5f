"""Every ``--option`` that a message of the library or the CLI names exists on some mavtool command."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import click

import mavtool
from mavtool.cli import COMMANDS, cli

OPTION = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*[a-z0-9]")
#: options of other programs that the package's texts mention
FOREIGN = {"--rpe-unit-foreign-placeholder"}


def _all_options() -> set[str]:
    ctx = click.Context(cli)
    opts: set[str] = {"--help", "--version", "--debug"}
    stack: list[click.Command] = [c for name in COMMANDS if (c := cli.get_command(ctx, name)) is not None]
    while stack:
        c = stack.pop()
        for p in c.params:
            if isinstance(p, click.Option):
                opts.update(o for o in p.opts + p.secondary_opts if o.startswith("--"))
        if isinstance(c, click.Group):
            stack.extend(c.commands.values())
    return opts


def _named_options() -> dict[str, list[str]]:
    """Options named in string literals (messages and hints, not docstrings) -> where."""
    found: dict[str, list[str]] = {}
    root = Path(mavtool.__file__).parent
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docstrings = {
            id(node.body[0].value)
            for node in ast.walk(tree)
            if isinstance(node, ast.Module | ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
            and node.body and isinstance(node.body[0], ast.Expr) and isinstance(node.body[0].value, ast.Constant)
        }
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
                for m in OPTION.findall(node.value):
                    found.setdefault(m, []).append(f"{path.relative_to(root)}:{node.lineno}")
    return found


def test_every_named_option_exists() -> None:
    have = _all_options()
    missing = {opt: where for opt, where in _named_options().items() if opt not in have and opt not in FOREIGN}
    assert not missing, f"messages name options that no command has: {missing}"
