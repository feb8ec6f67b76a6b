"""The ``t2r`` command line. Each sub-command group lives in its own module; plugins may add more.

User mistakes raise `T2RError`; `main` prints them as one line on stderr and exits with code 2.
"""

from __future__ import annotations

import logging
import sys

import typer

from t2r_toolkit.errors import T2RError

app = typer.Typer(
    name="t2r",
    help="t2r-toolkit: collect dexterous demonstrations while seeing how a robot hand would touch the object.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _mount() -> None:
    from t2r_toolkit.cli import collect, demo, evaluation, hands, plugins, record, retarget, sensors, synth, tasks

    app.command("plugins")(plugins.plugins)
    app.add_typer(hands.app, name="hands")
    sensors.app.command("record")(record.record)
    app.add_typer(sensors.app, name="sensors")
    demo.app.command("synth")(synth.synth)
    app.add_typer(demo.app, name="demo")
    app.add_typer(tasks.app, name="tasks")
    app.command("retarget")(retarget.retarget)
    app.command("eval")(evaluation.eval_command)
    app.command("collect")(collect.collect)
    from t2r_toolkit.cli import robots, teach

    app.command("teach")(teach.teach)
    robots.mount(app)
    from t2r_toolkit.cli import export

    app.add_typer(export.app, name="export")


@app.callback()
def _root(verbose: bool = typer.Option(False, "--verbose", "-v", help="Log debug messages.")) -> None:
    logging.basicConfig(level=logging.DEBUG if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``t2r`` console script."""
    from t2r_toolkit.plugins import get_plugins

    try:
        _mount()
        get_plugins().add_commands(app)
        code = app(args=argv, prog_name="t2r", standalone_mode=False)
        if isinstance(code, int):  # click returns the code of a typer.Exit in non-standalone mode
            return code
    except T2RError as exc:
        for line in str(exc).splitlines():
            print(f"error: {line}" if len(str(exc).splitlines()) == 1 else line, file=sys.stderr)
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        print("aborted", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # click usage errors
        import click

        if isinstance(exc, click.exceptions.ClickException):
            exc.show()
            return 2
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
