"""The ``mavtool`` command line: a thin click layer over the library.

Commands live in ``mavtool/commands/<name>.py`` and are imported only when they run,
so that start-up does not pay for matplotlib, OpenCV or casadi.
"""

from __future__ import annotations

import importlib
from typing import Any

import click

from mavtool import __version__
from mavtool.errors import EXIT_BAD_INPUT, EXIT_GATE, EXIT_INTERRUPTED, BadInput, GateFailed

#: command name -> "module:attribute" of its click command
COMMANDS: dict[str, str] = {
    "info": "mavtool.commands.info:info",
    "vio-eval": "mavtool.commands.vio_eval:vio_eval",
    "synth": "mavtool.commands.synth:synth",
    "allan": "mavtool.commands.allan:allan",
    "detect": "mavtool.commands.detect:detect",
    "plan": "mavtool.commands.plan:plan",
    "calib-mocap": "mavtool.commands.calib_mocap:calib_mocap",
    "sysid": "mavtool.commands.sysid:sysid",
}


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(COMMANDS))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in COMMANDS:
            module_name, attr = COMMANDS[cmd_name].split(":")
            try:
                module = importlib.import_module(module_name)
            except ModuleNotFoundError as exc:
                if exc.name == module_name:
                    return None  # not built yet
                raise
            command: click.Command = getattr(module, attr)
            return command
        return super().get_command(ctx, cmd_name)

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except BadInput as exc:
            click.echo(f"mavtool: error: {exc}", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        except GateFailed as exc:
            click.echo(f"mavtool: gate failed: {exc}", err=True)
            ctx.exit(EXIT_GATE)
        except KeyboardInterrupt:
            # click's default ("Aborted!", exit 1) would read as a failed gate; outputs are
            # written atomically, so none is left half-written
            click.echo("\nmavtool: interrupted", err=True)
            ctx.exit(EXIT_INTERRUPTED)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="mavtool")
def cli() -> None:
    """Turn MAV flight logs (ROS 1, ROS 2, MCAP) into the evaluations of the thesis."""


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="mavtool")


if __name__ == "__main__":  # pragma: no cover
    main()
