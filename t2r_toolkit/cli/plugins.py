"""``t2r plugins``: every plugin with its distribution, version and hooks; broken ones with their error (an import
that failed, a hook that raised, a name another plugin already registered: the error names both providers)."""

from __future__ import annotations

import typer

from t2r_toolkit.cli.output import emit_json, table
from t2r_toolkit.plugins import get_plugins


def plugins(as_json: bool = typer.Option(False, "--json", help="Print JSON.")) -> None:
    """List installed t2r plugins (built-ins included), their hooks and what they register."""
    loaded = get_plugins()
    loaded.collect_all()  # every kind's hooks, so that each plugin shows what it registers (or why it is broken)
    provided: dict[str, list[str]] = {}
    for kind, registry in loaded.registries.items():
        for entry in registry:
            provided.setdefault(entry.plugin, []).append(f"{kind}:{entry.name}")
    infos = sorted(loaded.info.values(), key=lambda p: (not p.builtin, p.name))
    if as_json:
        emit_json([{**p.__dict__, "registers": provided.get(p.name, [])} for p in infos])
        return
    rows = [(p.name, p.distribution or "-", p.version or "-", p.status, ", ".join(h.removeprefix("t2r_") for h in p.hooks) or "-")
            for p in infos]
    typer.echo(table(["PLUGIN", "DISTRIBUTION", "VERSION", "STATUS", "HOOKS"], rows))
    for p in infos:
        if p.error:
            typer.echo(f"{p.name}: {p.error}")
