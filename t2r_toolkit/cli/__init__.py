"""The ``t2r`` command line. Each sub-command group lives in its own module; plugins may add more.

Every command module is cheap to import: what a command needs (MuJoCo, mink, torch, viser, the stage modules) is
imported inside the command, when it runs, so ``t2r --help`` and ``t2r hands list`` start in well under a second.

`main` is the last-resort handler; nothing reaches the user as a traceback unless asked for with ``-v``:

- a `T2RError` (a user mistake: bad file, unknown name) prints as one line ``error: ...`` on stderr, exit code 2;
- a usage error (unknown command or option, bad or missing value) prints one line naming the command, with a
  "did you mean" for a misspelt command or option, exit code 2;
- anything else prints ``error: <Type>: <message>`` and how to see the traceback (``t2r -v ...``), exit code 1.
"""

from __future__ import annotations

import difflib
import logging
import sys
import traceback
from typing import Annotated

import typer

from t2r_toolkit.errors import T2RError

HELP = "t2r-toolkit: collect dexterous demonstrations while seeing how a robot hand would touch the object."
VERBOSE_FLAGS = ("-v", "--verbose")


def _print_version(value: bool) -> None:
    if value:
        from t2r_toolkit import __version__

        typer.echo(f"t2r-toolkit {__version__}")
        raise typer.Exit()


def _root(
    verbose: Annotated[bool, typer.Option(*VERBOSE_FLAGS, help="Log debug messages; show the traceback of an "
                                                             "unexpected error.")] = False,
    version: Annotated[bool, typer.Option("--version", callback=_print_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    logging.basicConfig(level=logging.DEBUG if verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")


def build_app() -> typer.Typer:
    """The ``t2r`` Typer app: the built-in commands, then each plugin's (a plugin whose hook fails is skipped)."""
    from t2r_toolkit.cli import (
        collect,
        demo,
        distill,
        evaluation,
        export,
        hands,
        plugins,
        retarget,
        robots,
        sensors,
        tasks,
        teach,
    )
    from t2r_toolkit.plugins import get_plugins

    app = typer.Typer(name="t2r", help=HELP, no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)
    app.callback()(_root)
    app.command("plugins")(plugins.plugins)
    app.add_typer(hands.app, name="hands")
    app.add_typer(sensors.app, name="sensors")
    app.add_typer(demo.app, name="demo")
    app.add_typer(tasks.app, name="tasks")
    app.command("retarget")(retarget.retarget)
    app.command("eval")(evaluation.eval_command)
    app.command("collect")(collect.collect)
    app.command("teach")(teach.teach)
    app.command("distill")(distill.distill)
    robots.mount(app)
    app.add_typer(export.app, name="export")
    get_plugins().add_commands(app)
    return app


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``t2r`` console script: runs the command, returns its exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        code = build_app()(args=argv, prog_name="t2r", standalone_mode=False)
        return code if isinstance(code, int) else 0  # a typer.Exit's code, in non-standalone mode
    except T2RError as exc:
        lines = str(exc).splitlines() or [type(exc).__name__]
        for line in lines:
            print(f"error: {line}" if len(lines) == 1 else line, file=sys.stderr)
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        print("aborted", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        return 130
    except typer.TyperException as exc:  # the usage errors of typer's (bundled) click
        message = usage_message(exc)
        if message:  # empty: the help was shown (a group called without a command)
            print(f"error: {message}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:  # `t2r ... | head`
        sys.stdout = None  # nothing more can be written; keep the interpreter from failing to flush at exit
        return 1
    except Exception as exc:  # noqa: BLE001 - the last resort: one line, the traceback on request
        if _verbose(argv):
            traceback.print_exc()
        first = (str(exc).strip().splitlines() or [""])[0]
        hint = "" if _verbose(argv) else " (rerun with 't2r -v ...' for the traceback)"
        print(f"error: {type(exc).__name__}{': ' + first if first else ''}{hint}", file=sys.stderr)
        return 1


def usage_message(exc: typer.TyperException) -> str:
    """A typer usage error as one line: ``t2r collect: no such option --episode; did you mean --episodes?``."""
    ctx = getattr(exc, "ctx", None)
    where = ctx.command_path if ctx is not None else "t2r"
    text = exc.format_message().strip()
    if not text:
        return ""
    possibilities = getattr(exc, "possibilities", None)  # an unknown option: the close matches typer found
    if possibilities:
        text = f"{exc.message}; did you mean {' or '.join(sorted(possibilities))}?"
    elif text.startswith("No such command") and "Did you mean" not in text and ctx is not None:
        name = text.split("'")[1] if text.count("'") >= 2 else ""
        commands = sorted(ctx.command.list_commands(ctx))
        close = difflib.get_close_matches(name, commands, n=3, cutoff=0.6)  # as typer does for subcommands
        text = text.rstrip(".") + (f"; did you mean {' or '.join(map(repr, close))}?" if close
                                   else f"; commands: {', '.join(commands)}")
    text = text.replace(". Did you mean", "; did you mean").replace("\n", " ").removesuffix(".")
    if text[:1].isupper() and text[1:2].islower():
        text = text[0].lower() + text[1:]
    return f"{where}: {text} (see '{where} --help')"


def _verbose(argv: list[str]) -> bool:
    """``-v``/``--verbose`` among the options before the command (where the root callback takes them)."""
    for arg in argv:
        if not arg.startswith("-"):
            return False
        if arg in VERBOSE_FLAGS:
            return True
    return False


if __name__ == "__main__":
    sys.exit(main())
