"""The plugin contract: guarded loading, broken plugins (an import, a hook, a duplicate name, a CLI command) that
never take the rest down, disabling, real install/uninstall."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
from conftest import ALLEGRO_SESSION_ENV, LEAP_TOML, REPO, make_plugin_dist, run_t2r, t2r

from t2r_toolkit.plugins import Plugins

HAND_PLUGIN = """
from t2r_toolkit import hookimpl

@hookimpl
def t2r_hands(register):
    register({path!r})
"""


def test_builtins_register_through_the_hooks():
    plugins = Plugins.load(entry_points=False)
    assert plugins.info["builtin.hands"].status == "ok"
    assert "t2r_hands" in plugins.info["builtin.hands"].hooks
    entry = plugins.hands.entry("leap")  # alias
    assert entry.name == "leap_right" and entry.plugin == "builtin.hands"
    assert plugins.hands.get("leap_right").dof == 16


def test_broken_plugin_is_listed_with_its_error_and_skipped(plugin_path):
    make_plugin_dist(plugin_path, "t2r-broken", "broken", "broken_plugin", "import does_not_exist_anywhere\n")
    plugins = Plugins.load()
    info = plugins.info["broken"]
    assert info.status == "broken"
    assert info.distribution == "t2r-broken" and info.version == "0.1"
    assert "ModuleNotFoundError" in info.error and "does_not_exist_anywhere" in info.error
    assert "leap_right" in plugins.hands  # the rest still loads


def test_plugin_whose_hook_raises_is_broken(plugin_path):
    make_plugin_dist(plugin_path, "t2r-raises", "raises", "raises_plugin", """
        from t2r_toolkit import hookimpl
        @hookimpl
        def t2r_tasks(register):
            raise RuntimeError("boom")
    """)
    plugins = Plugins.load()
    assert "pick" in plugins["tasks"]  # the kind's hooks run when it is first asked for: the others still register
    assert plugins.info["raises"].status == "broken"
    assert "t2r_tasks: RuntimeError: boom" in plugins.info["raises"].error


def test_hookimpl_without_spec_is_broken(plugin_path):
    make_plugin_dist(plugin_path, "t2r-typo", "typo", "typo_plugin", """
        from t2r_toolkit import hookimpl
        @hookimpl
        def t2r_handz(register):
            pass
    """)
    plugins = Plugins.load()
    assert plugins.info["typo"].status == "broken"
    assert "t2r_handz" in plugins.info["typo"].error


def test_duplicate_hand_name_marks_the_later_plugin_broken_naming_both_providers(plugin_path, tmp_path):
    copy = tmp_path / "leap_copy.toml"
    copy.write_text(LEAP_TOML.read_text().replace('aliases = ["leap"]', "aliases = []"))
    make_plugin_dist(plugin_path, "t2r-dup", "dup", "dup_plugin", HAND_PLUGIN.format(path=str(copy)))
    plugins = Plugins.load()
    assert plugins.hands.entry("leap_right").plugin == "builtin.hands"  # the built-in stays
    info = plugins.info["dup"]
    assert info.status == "broken"
    assert info.error == ("t2r_hands: hand name 'leap_right' is registered twice: by plugin 'builtin.hands' and by "
                          "plugin 'dup'; disable one with T2R_DISABLE_PLUGINS=dup")


def test_duplicate_alias_adds_none_of_that_plugins_hands(plugin_path, tmp_path):
    """All or nothing per hook: the plugin's other hand (a new name) is not half-registered either."""
    other = tmp_path / "other.toml"
    other.write_text(LEAP_TOML.read_text().replace('name = "leap_right"', 'name = "other_right"'))
    fine = tmp_path / "fine.toml"
    fine.write_text(LEAP_TOML.read_text().replace('name = "leap_right"', 'name = "fine_right"')
                    .replace('aliases = ["leap"]', "aliases = []"))
    make_plugin_dist(plugin_path, "t2r-alias", "alias", "alias_plugin", f"""
        from t2r_toolkit import hookimpl

        @hookimpl
        def t2r_hands(register):
            register({str(fine)!r})
            register({str(other)!r})
    """)
    plugins = Plugins.load()
    assert "'leap' is registered twice: by plugin 'builtin.hands' and by plugin 'alias'" in plugins.info["alias"].error
    assert "fine_right" not in plugins.hands and "other_right" not in plugins.hands
    assert plugins.hands.get("leap").name == "leap_right"


def test_a_duplicate_leaves_every_command_working_and_shows_in_t2r_plugins(plugin_path, tmp_path):
    """A plugin re-registering leap_right made every command exit 2, `t2r plugins` included."""
    copy = tmp_path / "leap_copy.toml"
    copy.write_text(LEAP_TOML.read_text())
    make_plugin_dist(plugin_path, "t2r-dup", "dup", "dup_plugin", HAND_PLUGIN.format(path=str(copy)))
    listed = t2r("hands", "list", "--json")
    assert listed.code == 0, listed.err
    assert "leap_right" in [h["name"] for h in json.loads(listed.out)]
    shown = t2r("plugins")
    assert shown.code == 0, shown.err
    row = next(line.split() for line in shown.out.splitlines() if line.startswith("dup "))
    assert row[:4] == ["dup", "t2r-dup", "0.1", "broken"]
    assert ("dup: t2r_hands: hand name 'leap_right' is registered twice: by plugin 'builtin.hands' and by plugin "
            "'dup'; disable one with T2R_DISABLE_PLUGINS=dup") in shown.out
    assert t2r("plugins", env={"T2R_DISABLE_PLUGINS": "dup"}).out.count("broken") == 0


COMMANDS_PLUGIN = """
import typer
from t2r_toolkit import hookimpl

@hookimpl
def t2r_commands(app):
    {body}
"""


def test_a_commands_hook_that_raises_is_broken_and_every_command_works(plugin_path):
    """It was a traceback on every command, --help included."""
    make_plugin_dist(plugin_path, "t2r-cmdboom", "cmdboom", "cmdboom_plugin",
                     COMMANDS_PLUGIN.format(body="raise RuntimeError('no commands today')"))
    listed = t2r("hands", "list")
    assert listed.code == 0 and listed.out.startswith("NAME "), listed.err
    assert t2r("--help").code == 0
    shown = t2r("plugins", "--json")
    assert shown.code == 0, shown.err
    row = {p["name"]: p for p in json.loads(shown.out)}["cmdboom"]
    assert row["status"] == "broken" and row["error"] == "t2r_commands: RuntimeError: no commands today"


def test_a_plugin_command_runs_and_one_taking_a_builtin_name_is_refused(plugin_path):
    make_plugin_dist(plugin_path, "t2r-hello", "hello", "hello_plugin", COMMANDS_PLUGIN.format(
        body="app.command('hello')(lambda: typer.echo('hello from a plugin'))"))
    make_plugin_dist(plugin_path, "t2r-clash", "clash", "clash_plugin", COMMANDS_PLUGIN.format(
        body="app.command('hello2')(lambda: typer.echo('2'))\n    app.command('eval')(lambda: typer.echo('mine'))"))
    hello = t2r("hello")
    assert (hello.code, hello.out) == (0, "hello from a plugin\n")
    clash = t2r("plugins", "--json")
    row = {p["name"]: p for p in json.loads(clash.out)}["clash"]
    assert row["status"] == "broken" and row["error"] == "t2r_commands: command 'eval' is already a t2r command"
    assert t2r("hello2").code == 2  # what the broken hook added is taken back, not half of it
    assert t2r("eval", "--help").out.count("Retarget, reconstruct") == 1  # the built-in eval


def test_disable_env_var_skips_named_plugins(plugin_path, monkeypatch):
    make_plugin_dist(plugin_path, "t2r-broken", "broken", "broken_plugin", "raise ImportError('never imported')\n")
    monkeypatch.setenv("T2R_DISABLE_PLUGINS", "broken, builtin.hands")
    plugins = Plugins.load()
    assert plugins.info["broken"].status == "disabled" and plugins.info["broken"].error is None
    assert plugins.info["builtin.hands"].status == "disabled"
    assert "leap_right" not in plugins.hands


def test_cli_plugins_lists_broken_with_error(plugin_path):
    make_plugin_dist(plugin_path, "t2r-broken", "broken", "broken_plugin", "import does_not_exist_anywhere\n")
    result = t2r("plugins", "--json")
    assert result.code == 0, result.err
    rows = {p["name"]: p for p in json.loads(result.out)}
    assert rows["broken"]["status"] == "broken" and "does_not_exist_anywhere" in rows["broken"]["error"]
    assert "hands:leap_right" in rows["builtin.hands"]["registers"]
    text = t2r("plugins")
    assert "broken: ModuleNotFoundError: No module named 'does_not_exist_anywhere'" in text.out


def _hands_listed(env: dict[str, str] | None = None) -> list[str]:
    result = run_t2r("hands", "list", "--json", env=env)  # a fresh interpreter, as after a real pip (un)install
    assert result.code == 0, result.err
    return [h["name"] for h in json.loads(result.out)]


def _location(dist: str) -> str | None:
    """Where ``dist`` is installed (its site-packages folder), or None."""
    from importlib.metadata import PackageNotFoundError, distribution

    try:
        return str(distribution(dist).locate_file(""))
    except PackageNotFoundError:
        return None


PIP = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
INSTALL = ["install", "--no-deps", "--no-build-isolation", "--no-index"]


def test_installing_the_allegro_plugin_adds_the_hand_and_uninstalling_removes_it(tmp_path):
    """A real pip install of plugins/t2r-allegro. Where it is installed in this environment: pip uninstall, then
    install again (restored afterwards). Where it is not (a fresh clone; the conftest installed it for the session
    into a folder of its own): without that folder, then with a second real install into another one."""
    session = os.environ.get(ALLEGRO_SESSION_ENV)
    if session:
        path = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p and p != session]
        uninstalled = _hands_listed({"PYTHONPATH": os.pathsep.join(path)})
        source = tmp_path / "src"
        shutil.copytree(REPO / "plugins" / "t2r-allegro", source)
        subprocess.run([*PIP, *INSTALL, "--target", str(tmp_path / "site"), str(source)], check=True,
                       capture_output=True)
        installed = _hands_listed({"PYTHONPATH": os.pathsep.join([str(tmp_path / "site"), *path])})
    else:
        install = [*PIP, *INSTALL, str(REPO / "plugins" / "t2r-allegro")]
        before = _location("t2r-allegro")
        try:
            subprocess.run([*PIP, "uninstall", "-y", "t2r-allegro"], check=True, capture_output=True)
            if _location("t2r-allegro") is not None:
                pytest.skip("t2r-allegro is also installed outside this environment (e.g. a venv over system "
                            "site-packages), so uninstalling it here cannot make it disappear")
            uninstalled = _hands_listed()
            subprocess.run(install, check=True, capture_output=True)
            installed = _hands_listed()
        finally:  # leave the environment as it was
            if before is not None and _location("t2r-allegro") != before:
                subprocess.run(install, check=True, capture_output=True)
            elif before is None and _location("t2r-allegro") is not None:
                subprocess.run([*PIP, "uninstall", "-y", "t2r-allegro"], check=True, capture_output=True)
    assert "leap_right" in uninstalled and "allegro_right" not in uninstalled
    assert "allegro_right" in installed and "leap_right" in installed
