"""The ``mavtool`` command line: a thin click layer over the library.

Commands live in ``mavtool/commands/<name>.py`` and are imported only when they run,
so that start-up does not pay for matplotlib, OpenCV or casadi.

Every command runs inside one output transaction (:func:`mavtool.io.output.output_transaction`):
its outputs appear together when it finishes (also when a gate fails) and not at all when it
stops on an error, Ctrl-C or SIGTERM. The errors of the library map to the exit codes of
:mod:`mavtool.errors`; anything else is a bug: one line, and ``--debug`` for the traceback.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import traceback
from typing import Any

import click

from mavtool import __version__
from mavtool.errors import (
    EXIT_BAD_INPUT,
    EXIT_GATE,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_TERMINATED,
    EXIT_USAGE,
    BadInput,
    GateFailed,
    ParamError,
    Terminated,
    UsageError,
)

#: command name -> "module:attribute" of its click command
COMMANDS: dict[str, str] = {
    "info": "mavtool.commands.info:info",
    "vio": "mavtool.commands.vio:vio",
    "vio-eval": "mavtool.commands.vio_eval:vio_eval",
    "synth": "mavtool.commands.synth:synth",
    "allan": "mavtool.commands.allan:allan",
    "detect": "mavtool.commands.detect:detect",
    "plan": "mavtool.commands.plan:plan",
    "calib-mocap": "mavtool.commands.calib_mocap:calib_mocap",
    "sysid": "mavtool.commands.sysid:sysid",
    "report": "mavtool.commands.report:report",
}

#: 128 + SIGPIPE: the shell's status of a program whose output pipe closed
EXIT_BROKEN_PIPE = 141

#: set by ``--debug`` (anywhere on the command line) or MAVTOOL_DEBUG=1: tracebacks for internal errors
DEBUG = {"on": False}


def _one_line(text: str) -> str:
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    return " ".join(lines) if lines else ""


#: ctx.meta key of the words after the program name (click empties ctx.args before the subcommand runs)
_ARGS_KEY = "mavtool.args"


def _invoked_command(group: click.Group, ctx: click.Context) -> click.Command | None:
    """The leaf command of this invocation (``plan sim`` for ``mavtool plan sim ...``)."""
    cmd: click.Command | None = group.get_command(ctx, ctx.invoked_subcommand) if ctx.invoked_subcommand else None
    words = [a for a in ctx.meta.get(_ARGS_KEY, []) if not a.startswith("-")][1:]
    while isinstance(cmd, click.Group) and words:
        sub = cmd.get_command(ctx, words.pop(0))
        if sub is None:
            break
        cmd = sub
    return cmd


def _flag_of(group: click.Group, ctx: click.Context, key: str) -> str | None:
    """The option of the invoked command that sets the parameter ``key`` (a dotted key's last part)."""
    name = key.split(".")[-1].split("[")[0]
    cmd = _invoked_command(group, ctx)
    for p in cmd.params if cmd is not None else []:
        if isinstance(p, click.Option) and p.name == name:
            return p.opts[0]
    return None


def _signal_behind(exc: BaseException) -> int | None:
    """SIGINT / SIGTERM when ``exc`` came from an interruption (in its chain, or one recorded meanwhile)."""
    from mavtool import interrupt

    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        seen.add(id(e))
        if isinstance(e, Terminated):
            return signal.SIGTERM
        if isinstance(e, KeyboardInterrupt):
            return signal.SIGINT
        e = e.__cause__ or e.__context__
    return interrupt.pending()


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

    def main(self, args: Any = None, prog_name: str | None = None, complete_var: str | None = None,
             standalone_mode: bool = True, **extra: Any) -> Any:
        """click's main, with click's own usage errors as one line (``mavtool: usage error: ...``, exit 2)."""
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.ClickException as exc:
            where = ""
            if isinstance(exc, click.UsageError) and exc.ctx is not None:
                where = f" (see '{exc.ctx.command_path} --help')"
            click.echo(f"mavtool: usage error: {_one_line(exc.format_message())}{where}", err=True)
            sys.exit(EXIT_USAGE)
        except click.exceptions.Abort as exc:  # a signal while click parsed the command line
            if isinstance(exc.__context__, Terminated):
                click.echo("\nmavtool: terminated", err=True)
                sys.exit(EXIT_TERMINATED)
            click.echo("\nmavtool: interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)
        sys.exit(rv if isinstance(rv, int) else 0)

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta[_ARGS_KEY] = list(args)
        return super().parse_args(ctx, args)

    def invoke(self, ctx: click.Context) -> Any:
        from mavtool import interrupt

        interrupt.clear()
        try:
            from mavtool.io.output import output_transaction

            with output_transaction(commit_on=(GateFailed,)):
                return super().invoke(ctx)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except ParamError as exc:
            flag = _flag_of(self, ctx, exc.key) if exc.source is None else None
            where = f" (option {flag})" if flag else ""
            click.echo(f"mavtool: usage error: {_one_line(str(exc))}{where}", err=True)
            ctx.exit(EXIT_USAGE)
        except UsageError as exc:
            click.echo(f"mavtool: usage error: {_one_line(str(exc))}", err=True)
            ctx.exit(EXIT_USAGE)
        except BadInput as exc:
            text = exc.render(lambda name: _flag_of(self, ctx, name))
            click.echo(f"mavtool: error: {_one_line(text)}", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        except GateFailed as exc:
            click.echo(f"mavtool: gate failed: {_one_line(str(exc))}", err=True)
            ctx.exit(EXIT_GATE)
        except Terminated:
            click.echo("\nmavtool: terminated", err=True)
            ctx.exit(EXIT_TERMINATED)
        except KeyboardInterrupt:
            # click's default ("Aborted!", exit 1) would read as a failed gate; the output
            # transaction has removed what the command had written
            click.echo("\nmavtool: interrupted", err=True)
            ctx.exit(EXIT_INTERRUPTED)
        except BrokenPipeError:  # the reader of our output went away (| head): stop quietly, as 'yes | head' does
            _silence_output()
            ctx.exit(EXIT_BROKEN_PIPE)
        except MemoryError:
            click.echo("mavtool: error: out of memory; lower the sizes the parameters ask for", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        except Exception as exc:
            signum = _signal_behind(exc)
            if signum is not None:  # a C extension turned the Ctrl-C / SIGTERM into another error
                click.echo("\nmavtool: terminated" if signum == signal.SIGTERM else "\nmavtool: interrupted", err=True)
                ctx.exit(EXIT_TERMINATED if signum == signal.SIGTERM else EXIT_INTERRUPTED)
            if DEBUG["on"]:
                traceback.print_exc()
            msg = _one_line(f"{type(exc).__name__}: {exc}")[:300]
            hint = "" if DEBUG["on"] else "; rerun with --debug for the traceback"
            click.echo(f"mavtool: internal error: {msg}{hint}", err=True)
            ctx.exit(EXIT_INTERNAL)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="mavtool")
@click.option("--debug", is_flag=True, help="Show the traceback of an internal error (also accepted after the command).")
def cli(debug: bool) -> None:
    """Turn MAV flight logs (ROS 1, ROS 2, MCAP) into the evaluations of the thesis."""
    if debug:
        DEBUG["on"] = True


def split_debug(argv: list[str]) -> tuple[list[str], bool]:
    """``argv`` without ``--debug`` (before a ``--``), and whether it was there."""
    out: list[str] = []
    found = False
    for i, a in enumerate(argv):
        if a == "--":
            out.extend(argv[i:])
            break
        if a == "--debug":
            found = True
            continue
        out.append(a)
    return out, found


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point."""
    from mavtool import interrupt

    interrupt.install()
    args, debug = split_debug(list(sys.argv[1:] if argv is None else argv))
    DEBUG["on"] = debug or os.environ.get("MAVTOOL_DEBUG", "") not in ("", "0")
    try:
        cli.main(args=args, prog_name="mavtool")
    except Terminated:  # arrived outside a command (while click parsed the line)
        _exit_now(EXIT_TERMINATED)
    except KeyboardInterrupt:
        _exit_now(EXIT_INTERRUPTED)
    except SystemExit as exc:
        if exc.code in (EXIT_INTERRUPTED, EXIT_TERMINATED):
            _exit_now(int(exc.code))
        raise


def _silence_output() -> None:
    """Point stdout and stderr at /dev/null, so that flushing them at exit raises nothing more."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        try:
            os.dup2(devnull, stream.fileno())
        except (OSError, ValueError, AttributeError):
            pass
    os.close(devnull)


def _exit_now(code: int) -> None:
    """Exit with ``code`` after an interruption, everything cleaned up and flushed.

    A plain exit after a Ctrl-C that landed inside an import makes CPython end the process
    by SIGINT (status -2 instead of 130); the clean-up (outputs, reader processes) has run
    by then, so the exit is immediate.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    main()
