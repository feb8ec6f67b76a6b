"""Guarded plugin loading and the registries that plugins fill.

`Plugins.load()` registers the built-ins, then loads every entry point of the group
``t2r`` one by one: a plugin that fails to import, whose hook raises, that registers a
name another plugin already holds (the error names both providers) or that adds a CLI
command whose name is taken is recorded as broken with its error and skipped, never
fatal: ``t2r plugins`` shows it, everything else works. ``T2R_DISABLE_PLUGINS=a,b``
skips the named plugins (entry-point names or built-in names) without importing them.

A kind's registration hooks run when that kind is first asked for (``plugins.hands``,
``plugins["tasks"]``), so ``t2r hands list`` never builds the tasks' scenes; importing a
plugin module must stay cheap (its hooks import what they register).
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
import logging
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, TypeVar

import pluggy

from t2r_toolkit import hookspecs
from t2r_toolkit.errors import PluginError, T2RError, UnknownNameError

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "t2r"
DISABLE_ENV = "T2R_DISABLE_PLUGINS"

# Built-in plugins: modules inside the toolkit that implement hooks exactly as an external plugin would.
BUILTIN_PLUGINS: dict[str, str] = {
    "builtin.hands": "t2r_toolkit.hands.builtin",
    "builtin.sensors": "t2r_toolkit.sensors.builtin",
    "builtin.retargeters": "t2r_toolkit.retarget.builtin",
    "builtin.tasks": "t2r_toolkit.tasks.builtin",
    "builtin.robots": "t2r_toolkit.robot.builtin",
    "builtin.frame_processors": "t2r_toolkit.export.builtin",
}

T = TypeVar("T")


@dataclass(frozen=True)
class Entry(Generic[T]):
    """One registered thing: its name, the object, which plugin provided it, and its aliases."""

    name: str
    value: T
    plugin: str
    aliases: tuple[str, ...] = ()


class Registry(Generic[T]):
    """Name -> `Entry` for one kind (hands, tasks, ...), with aliases and duplicate detection."""

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: dict[str, Entry[T]] = {}
        self._aliases: dict[str, str] = {}

    def add(self, name: str, value: T, plugin: str, aliases: tuple[str, ...] = ()) -> None:
        for key in (name, *aliases):
            owner = self._owner(key)
            if owner is not None:
                raise PluginError(
                    f"{self.kind[:-1]} name {key!r} is registered twice: by plugin {owner.plugin!r} "
                    f"and by plugin {plugin!r}; disable one with {DISABLE_ENV}={plugin}"
                )
        self._entries[name] = Entry(name, value, plugin, tuple(aliases))
        for alias in aliases:
            self._aliases[alias] = name

    def add_all(self, entries: list[tuple[str, T, tuple[str, ...]]], plugin: str) -> None:
        """Add one plugin's entries, all or none: a `PluginError` (a name already held, or given twice) adds none."""
        seen: set[str] = set()
        for name, _, aliases in entries:
            for key in (name, *aliases):
                owner = self._owner(key)
                if owner is not None or key in seen:
                    by = f"plugin {owner.plugin!r}" if owner is not None else "the same plugin"
                    raise PluginError(f"{self.kind[:-1]} name {key!r} is registered twice: by {by} "
                                      f"and by plugin {plugin!r}; disable one with {DISABLE_ENV}={plugin}")
                seen.add(key)
        for name, value, aliases in entries:
            self.add(name, value, plugin, aliases)

    def _owner(self, key: str) -> Entry[T] | None:
        if key in self._entries:
            return self._entries[key]
        if key in self._aliases:
            return self._entries[self._aliases[key]]
        return None

    def entry(self, name: str) -> Entry[T]:
        found = self._owner(name)
        if found is None:
            raise UnknownNameError(self.kind[:-1].replace("_", " "), name, self.names(with_aliases=True))
        return found

    def get(self, name: str) -> T:
        return self.entry(name).value

    def names(self, with_aliases: bool = False) -> list[str]:
        names = sorted(self._entries)
        return sorted(names + list(self._aliases)) if with_aliases else names

    def __iter__(self) -> Iterator[Entry[T]]:
        return iter(self._entries[n] for n in self.names())

    def __contains__(self, name: str) -> bool:
        return self._owner(name) is not None

    def __len__(self) -> int:
        return len(self._entries)


@dataclass
class PluginInfo:
    """What ``t2r plugins`` shows for one plugin."""

    name: str
    distribution: str | None
    version: str | None
    status: str  # "ok" | "broken" | "disabled"
    hooks: list[str] = field(default_factory=list)
    error: str | None = None
    builtin: bool = False


def _load_hand(path: Any) -> Any:
    from t2r_toolkit.hands.spec import load_hand_spec

    return load_hand_spec(Path(str(path)))


def _load_layout(path: Any) -> Any:
    from t2r_toolkit.sensors.layout import load_layout

    return load_layout(Path(str(path)))


# kind -> (hook name, loader for declarative kinds or None for `register(name, obj)` kinds)
KINDS: dict[str, tuple[str, Callable[[Any], Any] | None]] = {
    "hands": ("t2r_hands", _load_hand),
    "tactile_layouts": ("t2r_tactile_layouts", _load_layout),
    "sensor_drivers": ("t2r_sensor_drivers", None),
    "tasks": ("t2r_tasks", None),
    "retargeters": ("t2r_retargeters", None),
    "robots": ("t2r_robots", None),
    "frame_processors": ("t2r_frame_processors", None),
}


def disabled_plugins() -> set[str]:
    return {p.strip() for p in os.environ.get(DISABLE_ENV, "").split(",") if p.strip()}


class Plugins:
    """The loaded plugin set: a pluggy manager, per-plugin status, and one `Registry` per kind."""

    def __init__(self) -> None:
        self.pm = pluggy.PluginManager(hookspecs.PROJECT)
        self.pm.add_hookspecs(hookspecs)
        self._info: dict[str, PluginInfo] = {}
        """Plugin name -> status, complete once every kind's hooks ran (`info` runs them)."""
        self.registries: dict[str, Registry[Any]] = {kind: Registry(kind) for kind in KINDS}
        self._collected: set[str] = set()

    # -- loading -------------------------------------------------------------------------------
    @classmethod
    def load(cls, *, entry_points: bool = True) -> Plugins:
        self = cls()
        disabled = disabled_plugins()
        for name, module_name in BUILTIN_PLUGINS.items():
            if name in disabled:
                self._info[name] = PluginInfo(name, "t2r-toolkit", _version("t2r-toolkit"), "disabled", builtin=True)
                continue
            self._register(name, importlib.import_module(module_name), "t2r-toolkit", builtin=True)
        if entry_points:
            for ep in md.entry_points(group=ENTRY_POINT_GROUP):
                dist = ep.dist.name if ep.dist is not None else None
                version = ep.dist.version if ep.dist is not None else None
                if ep.name in disabled:
                    self._info[ep.name] = PluginInfo(ep.name, dist, version, "disabled")
                    continue
                if ep.name in self._info:  # the first one stays; this one is listed under its distribution
                    other = self._info[ep.name].distribution
                    key = f"{ep.name} ({dist})"
                    self._info[key] = PluginInfo(key, dist, version, "broken", error=(
                        f"plugin name {ep.name!r} is used twice: by {other!r} and by {dist!r}; uninstall one"))
                    log.warning("plugin %r of %s is not loaded: the name is taken by %s", ep.name, dist, other)
                    continue
                try:
                    module = ep.load()
                except Exception as exc:  # a broken plugin must not take the toolkit down
                    log.warning("plugin %r (%s) failed to load: %s", ep.name, dist, exc)
                    self._info[ep.name] = PluginInfo(ep.name, dist, version, "broken", error=_describe(exc))
                    continue
                self._register(ep.name, module, dist, version=version)
        return self

    def _register(self, name: str, module: Any, dist: str | None, *, version: str | None = None, builtin: bool = False) -> None:
        try:
            self.pm.register(module, name=name)
            self.pm.check_pending()
        except Exception as exc:
            if self.pm.is_registered(module):
                self.pm.unregister(module)
            self._info[name] = PluginInfo(name, dist, version, "broken", error=_describe(exc), builtin=builtin)
            return
        hooks = sorted(h.name for h in self.pm.get_hookcallers(module) or [])
        self._info[name] = PluginInfo(name, dist, version or _version(dist), "ok", hooks=hooks, builtin=builtin)

    def _collect(self, kind: str) -> None:
        """Call each plugin's hook for ``kind`` separately, so each entry knows its provider; a plugin whose hook
        raises or registers a name already held is broken, and none of its entries of that kind is kept (its other
        kinds are, whichever kind is asked for first)."""
        hook_name, loader = KINDS[kind]
        registry = self.registries[kind]
        for impl in getattr(self.pm.hook, hook_name).get_hookimpls():
            plugin = impl.plugin_name
            staged: list[tuple[str, Any, tuple[str, ...]]] = []

            def register(*args: Any, _staged=staged, _loader=loader) -> None:
                if _loader is not None:
                    (path,) = args
                    value = _loader(path)
                    _staged.append((value.name, value, tuple(getattr(value, "aliases", ()))))
                else:
                    name, obj = args
                    _staged.append((name, obj, ()))

            try:
                impl.function(register=register)
                registry.add_all(staged, plugin)
            except T2RError as exc:
                self._mark_broken(plugin, f"{hook_name}: {exc}")
            except Exception as exc:  # noqa: BLE001 - a plugin's bug is its own: marked broken, the rest loads
                self._mark_broken(plugin, f"{hook_name}: {_describe(exc)}")

    def _mark_broken(self, plugin: str, error: str) -> None:
        log.warning("plugin %r is broken: %s", plugin, error)
        info = self._info[plugin]
        info.status = "broken"
        info.error = error if info.error is None else f"{info.error}; {error}"

    # -- access --------------------------------------------------------------------------------
    def __getitem__(self, kind: str) -> Registry[Any]:
        if kind not in self._collected:
            self._collected.add(kind)  # first, so that a hook asking for its own kind does not recurse
            self._collect(kind)
        return self.registries[kind]

    @property
    def hands(self) -> Registry[Any]:
        return self["hands"]

    @property
    def info(self) -> dict[str, PluginInfo]:
        """Plugin name -> `PluginInfo`, after every kind's hooks ran (a hook that fails marks its plugin broken)."""
        self.collect_all()
        return self._info

    def collect_all(self) -> None:
        """Run every kind's registration hooks (``t2r plugins`` shows what each plugin registered)."""
        for kind in KINDS:
            self[kind]

    def broken(self) -> list[PluginInfo]:
        return [p for p in self.info.values() if p.status == "broken"]

    def add_commands(self, app: Any) -> None:
        """Each plugin's `t2r_commands` hook on ``app``, one by one: a hook that raises, or adds a command or group
        whose name is taken, is broken and what it added is taken back."""
        for impl in self.pm.hook.t2r_commands.get_hookimpls():
            before = (list(app.registered_commands), list(app.registered_groups))
            taken = command_names(app)
            try:
                impl.function(app=app)
                added = command_names(app, since=before)
                clash = sorted(set(added) & taken) or sorted({n for n in added if added.count(n) > 1})
                if clash:
                    raise PluginError(f"command {clash[0]!r} is already a t2r command")
            except Exception as exc:  # noqa: BLE001 - a plugin's bug is its own: marked broken, the rest works
                app.registered_commands[:], app.registered_groups[:] = before
                error = str(exc) if isinstance(exc, T2RError) else _describe(exc)
                self._mark_broken(impl.plugin_name, f"t2r_commands: {error}")


def command_names(app: Any, since: tuple[list, list] | None = None) -> list[str] | set[str]:
    """The names of ``app``'s commands and groups (a set), or those added after ``since`` (a list, repeats kept)."""
    commands, groups = app.registered_commands, app.registered_groups
    if since is not None:
        commands = [c for c in commands if not any(c is b for b in since[0])]
        groups = [g for g in groups if not any(g is b for b in since[1])]
    names = [c.name or c.callback.__name__.replace("_", "-") for c in commands if c.callback is not None]
    names += [n for n in (g.name or g.typer_instance.info.name for g in groups) if isinstance(n, str)]
    return names if since is not None else set(names)


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _version(dist: str | None) -> str | None:
    if dist is None:
        return None
    try:
        return md.version(dist)
    except md.PackageNotFoundError:
        return None


_loaded: Plugins | None = None


def get_plugins(*, reload: bool = False) -> Plugins:
    """The process-wide plugin set, loaded on first use."""
    global _loaded
    if _loaded is None or reload:
        _loaded = Plugins.load()
    return _loaded


def reset() -> None:
    """Forget the loaded plugin set: the next `get_plugins` loads it again (after sys.path or the environment
    changed, e.g. between commands run in one process)."""
    global _loaded
    _loaded = None
