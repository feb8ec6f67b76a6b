"""``t2r tasks``: list the registered manipulation tasks and show one's objects, ranges and limits."""

from __future__ import annotations

from typing import Any

import typer

from t2r_toolkit.cli.output import emit_json, table
from t2r_toolkit.plugins import get_plugins

app = typer.Typer(help="Manipulation tasks: list them, show one's objects, randomisation ranges and limits.",
                  no_args_is_help=True)


@app.command("list")
def list_tasks(as_json: bool = typer.Option(False, "--json", help="Print JSON.")) -> None:
    """Every registered task: name, objects, completion metric, providing plugin."""
    entries = list(get_plugins()["tasks"])
    if as_json:
        emit_json([{"name": e.name, "description": e.value.description, "objects": e.value.objects,
                    "metric": e.value.metric, "success_level": e.value.config.success_level, "plugin": e.plugin}
                   for e in entries])
        return
    rows = [(e.name, " ".join(e.value.objects), e.value.metric, e.plugin) for e in entries]
    typer.echo(table(["NAME", "OBJECTS", "METRIC", "PLUGIN"], rows))


@app.command("show")
def show(
    name: str = typer.Argument(..., help="Task name."),
    as_json: bool = typer.Option(False, "--json", help="Print the whole config as JSON."),
) -> None:
    """The task's objects, its config (goal, randomisation ranges) and its safety limits."""
    entry = get_plugins()["tasks"].entry(name)
    task = entry.value
    config = task.config.model_dump(mode="json")
    if as_json:
        emit_json({"name": entry.name, "description": task.description, "metric": task.metric,
                   "plugin": entry.plugin, "config": config})
        return
    typer.echo(f"{entry.name}: {task.description}")
    typer.echo(f"metric: {task.metric}; success at completion >= {task.config.success_level:g}")
    typer.echo(f"plugin: {entry.plugin}")
    typer.echo("\nobjects (the first is the default):")
    rows = [(n, o["kind"], " ".join(f"{d:.3f}" for d in o["dims"]), _fmt(o.get("mass", "-")), _fmt(o["friction"]))
            for n, o in config.pop("objects").items()]
    typer.echo(table(["NAME", "KIND", "DIMS [m]", "MASS [kg]", "FRICTION"], rows))
    limits = config.pop("limits")
    typer.echo("\nconfig ([low, high] ranges are sampled uniformly from the seed):")
    for key, value in _flatten(config):
        typer.echo(f"  {key} = {_fmt(value)}")
    typer.echo("\nsafety limits:")
    for key, value in _flatten(limits):
        typer.echo(f"  {key} = {_fmt(value)}")


def _flatten(d: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for key, value in d.items():
        if isinstance(value, dict):
            out += _flatten(value, f"{prefix}{key}.")
        else:
            out.append((prefix + key, value))
    return out


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)
