"""Click parameter types shared by the commands."""

from __future__ import annotations

import os
from typing import Any

import click

from mavtool.errors import BadInput


class InputPath(click.Path):
    """An input file or folder that must exist: a missing one is bad input (exit 3, one line), as a
    missing file named inside a config or a ``LOG:TOPIC`` is, not click's usage error."""

    def __init__(self, *, file_okay: bool = True, dir_okay: bool = True, path_type: Any = None) -> None:
        super().__init__(exists=False, file_okay=file_okay, dir_okay=dir_okay, path_type=path_type)

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        path = os.fspath(value)
        if isinstance(param, click.Option):
            name = param.opts[0]
        else:
            name = param.human_readable_name if param is not None else "input"
        if not os.path.exists(path):
            raise BadInput(path, f"{name}: no such file or folder")
        if os.path.isdir(path) and not self.dir_okay:
            raise BadInput(path, f"{name}: is a folder, a file is needed")
        if not os.path.isdir(path) and not self.file_okay:
            raise BadInput(path, f"{name}: is a file, a folder is needed")
        if not os.access(path, os.R_OK):
            raise BadInput(path, f"{name}: cannot be read (permission denied)")
        return super().convert(value, param, ctx)
