"""The plugin contract: guarded loading, broken plugins, duplicates, disabling, real install/uninstall."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import LEAP_TOML, REPO, make_plugin_dist, run_t2r
from t2r_toolkit.errors import PluginError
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


def test_duplicate_hand_name_names_both_providers(plugin_path, tmp_path):
    copy = tmp_path / "leap_copy.toml"
    copy.write_text(LEAP_TOML.read_text().replace('aliases = ["leap"]', "aliases = []"))
    make_plugin_dist(plugin_path, "t2r-dup", "dup", "dup_plugin", HAND_PLUGIN.format(path=str(copy)))
    with pytest.raises(PluginError) as err:
        Plugins.load()
    message = str(err.value)
    assert "'leap_right'" in message and "'builtin.hands'" in message and "'dup'" in message


def test_duplicate_alias_is_an_error_too(plugin_path, tmp_path):
    copy = tmp_path / "other.toml"
    copy.write_text(LEAP_TOML.read_text().replace('name = "leap_right"', 'name = "other_right"'))
    make_plugin_dist(plugin_path, "t2r-alias", "alias", "alias_plugin", HAND_PLUGIN.format(path=str(copy)))
    with pytest.raises(PluginError, match="'leap' is registered twice"):
        Plugins.load()


def test_disable_env_var_skips_named_plugins(plugin_path, monkeypatch):
    make_plugin_dist(plugin_path, "t2r-broken", "broken", "broken_plugin", "raise ImportError('never imported')\n")
    monkeypatch.setenv("T2R_DISABLE_PLUGINS", "broken, builtin.hands")
    plugins = Plugins.load()
    assert plugins.info["broken"].status == "disabled" and plugins.info["broken"].error is None
    assert plugins.info["builtin.hands"].status == "disabled"
    assert "leap_right" not in plugins.hands


def test_cli_plugins_lists_broken_with_error(plugin_path):
    make_plugin_dist(plugin_path, "t2r-broken", "broken", "broken_plugin", "import does_not_exist_anywhere\n")
    result = run_t2r("plugins", "--json")
    assert result.code == 0, result.err
    rows = {p["name"]: p for p in json.loads(result.out)}
    assert rows["broken"]["status"] == "broken" and "does_not_exist_anywhere" in rows["broken"]["error"]
    assert "hands:leap_right" in rows["builtin.hands"]["registers"]
    text = run_t2r("plugins")
    assert "broken: ModuleNotFoundError: No module named 'does_not_exist_anywhere'" in text.out


def _hands_listed() -> list[str]:
    result = run_t2r("hands", "list", "--json")
    assert result.code == 0, result.err
    return [h["name"] for h in json.loads(result.out)]


def _location(dist: str) -> str | None:
    """Where ``dist`` is installed (its site-packages folder), or None."""
    from importlib.metadata import PackageNotFoundError, distribution

    try:
        return str(distribution(dist).locate_file(""))
    except PackageNotFoundError:
        return None


def test_installing_the_allegro_plugin_adds_the_hand_and_uninstalling_removes_it():
    """A real pip uninstall / install of plugins/t2r-allegro in this environment, restored afterwards."""
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    install = [*pip, "install", "--no-deps", "--no-build-isolation", str(REPO / "plugins" / "t2r-allegro")]
    before = _location("t2r-allegro")
    try:
        subprocess.run([*pip, "uninstall", "-y", "t2r-allegro"], check=True, capture_output=True)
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
            subprocess.run([*pip, "uninstall", "-y", "t2r-allegro"], check=True, capture_output=True)
    assert "leap_right" in uninstalled and "allegro_right" not in uninstalled
    assert "allegro_right" in installed and "leap_right" in installed
