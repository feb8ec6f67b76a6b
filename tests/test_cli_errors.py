"""The CLI's last-resort handler: usage errors in one line with a "did you mean", unexpected errors as
``error: <Type>: <message>`` (the traceback with ``-v``), ``--version``, and no dependence on a separate click."""

from __future__ import annotations

import sys

import pytest
from conftest import make_plugin_dist, t2r

from t2r_toolkit import __version__


@pytest.mark.parametrize(("args", "line"), [
    (["bogus"], ("error: t2r: no such command 'bogus'; commands: collect, demo, distill, eval, export, hands, plugins, "
                 "replay, retarget, robots, sensors, tasks, teach (see 't2r --help')")),
    (["colect"], "error: t2r: no such command 'colect'; did you mean 'collect'? (see 't2r --help')"),
    (["hands", "lst"], "error: t2r hands: no such command 'lst'; did you mean 'list'? (see 't2r hands --help')"),
    (["eval"], "error: t2r eval: missing argument 'demos' (see 't2r eval --help')"),
    (["collect", "--rate", "abc"], ("error: t2r collect: invalid value for '--rate': Input should be a valid "
                                    "number, unable to parse string as a number (see 't2r collect --help')")),
    (["collect", "--episode", "1"], ("error: t2r collect: no such option: --episode; did you mean --episodes? "
                                     "(see 't2r collect --help')")),
    (["hands", "list", "--jsn"], ("error: t2r hands list: no such option: --jsn; did you mean --json? "
                                  "(see 't2r hands list --help')")),
])
def test_a_usage_error_is_one_line_exit_2(args, line):
    """Each of these was ~50 lines of traceback ending in ModuleNotFoundError: No module named 'click' (exit 1)."""
    result = t2r(*args)
    assert (result.code, result.out, result.err) == (2, "", line + "\n")


def test_a_misspelt_registered_name_gets_a_suggestion():
    result = t2r("tasks", "show", "rotat", only_builtins=True)
    assert result.code == 2
    assert result.err == ("error: no task named 'rotat'; registered: drawer, pick, rotate, wipe; "
                          "did you mean 'rotate'?\n")


def test_version():
    result = t2r("--version")
    assert (result.code, result.out, result.err) == (0, f"t2r-toolkit {__version__}\n", "")


def test_the_handler_needs_no_click_besides_typers_own(monkeypatch):
    """typer 0.29 bundles its click; the stand-alone click package may be missing (None in sys.modules makes
    ``import click`` fail as if it were not installed)."""
    monkeypatch.setitem(sys.modules, "click", None)
    result = t2r("bogus")
    assert result.code == 2 and result.err.startswith("error: t2r: no such command 'bogus'")
    assert t2r("--version").code == 0


FAILING_COMMAND = """
import typer
from t2r_toolkit import hookimpl

def explode(count: int = 3):
    '''A command with a bug.'''
    raise ValueError(f"an unexpected value: {count}\\nsecond line")

@hookimpl
def t2r_commands(app):
    app.command("explode")(explode)
"""


def test_an_unexpected_error_is_one_line_with_a_hint_and_the_traceback_with_v(plugin_path):
    make_plugin_dist(plugin_path, "t2r-explode", "explode", "explode_plugin", FAILING_COMMAND)
    result = t2r("explode")
    assert result.code == 1
    assert result.err == "error: ValueError: an unexpected value: 3 (rerun with 't2r -v ...' for the traceback)\n"
    verbose = t2r("-v", "explode", "--count", "4")
    assert verbose.code == 1
    lines = verbose.err.splitlines()
    assert lines[0] == "Traceback (most recent call last):"
    assert 'explode_plugin.py", line 7, in explode' in verbose.err and "ValueError: an unexpected value: 4" in lines
    assert lines[-1] == "error: ValueError: an unexpected value: 4"


def test_a_user_mistake_stays_one_line_exit_2():
    result = t2r("hands", "show", "/no/such/hand.toml")
    assert result.code == 2 and result.err.count("\n") == 1 and result.err.startswith("error: ")
