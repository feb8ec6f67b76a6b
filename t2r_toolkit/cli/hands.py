"""``t2r hands``: list, show, check and scaffold robot hands."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from t2r_toolkit.cli.output import emit_json, table
from t2r_toolkit.errors import ConfigError, ConfigErrors, T2RError
from t2r_toolkit.plugins import get_plugins

if TYPE_CHECKING:
    from t2r_toolkit.hands.spec import HandSpec

app = typer.Typer(help="Robot hands: list, show, check, and scaffold a new hand plugin.", no_args_is_help=True)


ALLOW_OUTSIDE_HELP = "Let a hand file given by path read a model (and meshes, includes) outside its own folder."


COLLISION_HELP = ("The hand's collision geoms: model (as its model file has them) or capsules (each box, cylinder "
                  "and mesh as its fitted capsule, within the hand file's collision.tolerance); default: the hand "
                  "file's collision.geoms.")


def get_hand_spec(name_or_path: str, *, allow_outside: bool = False, collision: str | None = None) -> HandSpec:
    """A registered hand by name or alias, or a hand file by path (`t2r_toolkit.hands.spec.find_hand`), with
    ``--collision`` applied."""
    from t2r_toolkit.hands.spec import find_hand

    return find_hand(name_or_path, allow_outside=allow_outside, collision=collision)


@app.command("list")
def list_hands(as_json: bool = typer.Option(False, "--json", help="Print JSON.")) -> None:
    """Every registered hand: name, side, DoF, tactile regions, providing plugin."""
    entries = list(get_plugins().hands)
    if as_json:
        emit_json([{"name": e.name, "aliases": list(e.aliases), "side": e.value.side, "dof": e.value.dof,
                    "regions": e.value.region_names, "plugin": e.plugin, "file": str(e.value.file)} for e in entries])
        return
    rows = [(e.name, e.value.side, e.value.dof, len(e.value.region_names), " ".join(e.value.region_names) or "-", e.plugin)
            for e in entries]
    typer.echo(table(["NAME", "SIDE", "DOF", "K", "TACTILE REGIONS", "PLUGIN"], rows, right=(2, 3)))


@app.command("show")
def show(
    name: str = typer.Argument(..., help="Hand name, alias or path to a hand file."),
    allow_outside: bool = typer.Option(False, "--allow-outside", help=ALLOW_OUTSIDE_HELP),
    view: bool = typer.Option(False, "--view", help="Open the hand in the viewer: frames, keypoint "
                              "correspondences, tactile regions."),
    screenshot: Path | None = typer.Option(None, "--screenshot", help="With --view: save the view as a PNG (headless "
                                           "Chromium) and exit."),
    host: str = typer.Option("127.0.0.1", "--host", help="Viewer address; loopback unless you mean to share it."),
    port: int = typer.Option(8080, "--port", help="Viewer port (0: a free one)."),
) -> None:
    """Joints with limits, the keypoint map, tactile regions with their geoms and human pairs."""
    import numpy as np

    from t2r_toolkit.hands.model import build_hand

    spec = get_hand_spec(name, allow_outside=allow_outside)
    hand = build_hand(spec)
    typer.echo(f"{spec.name} ({spec.side} hand, {spec.dof} DoF) from {spec.file}")
    if spec.description:
        typer.echo(spec.description)
    typer.echo(f"model: {spec.model_path.name}  base body: {spec.base.body}")
    typer.echo("\njoints (action order):")
    rows = [(i, j, f"{lo:+.3f}", f"{hi:+.3f}", f"{np.degrees(lo):+.1f}..{np.degrees(hi):+.1f}")
            for i, (j, lo, hi) in enumerate(zip(spec.joints, hand.lower, hand.upper))]
    typer.echo(table(["#", "JOINT", "LOWER", "UPPER", "DEG"], rows, right=(0,)))
    if hand.report.mimic_joints:
        typer.echo("\nmimic joints (equality constraints): " +
                   ", ".join(f"{j} <- {leader}" for j, leader in hand.report.mimic_joints.items()))
    typer.echo("\nkeypoints (human MANO index -> robot frame):")
    typer.echo(table(["HUMAN", "FRAME", "TYPE", "WEIGHT"],
                     [(k.human, k.frame, k.type, k.weight) for k in spec.keypoints], right=(0,)))
    typer.echo("\ntactile regions:")
    typer.echo(table(["REGION", "HUMAN", "SENSOR", "GEOMS"],
                     [(r, c.human, c.sensor or "-", " ".join(c.geoms)) for r, c in spec.tactile_regions.items()]))
    if view or screenshot is not None:
        _view(hand, screenshot, host, port)


def _view(hand, screenshot: Path | None, host: str, port: int) -> None:
    import time

    from t2r_toolkit.cli.hand_view import build_scene
    from t2r_toolkit.cli.hand_view import screenshot as take_screenshot
    from t2r_toolkit.viewer import serve

    server = serve(host, 0 if screenshot is not None else port)
    try:
        target, eye = build_scene(server, hand)
        if screenshot is not None:
            take_screenshot(server, target, eye, screenshot)
            typer.echo(f"wrote {screenshot}")
            return
        typer.echo(f"viewer: http://{host}:{server.get_port()} (Ctrl-C to quit)")
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


@app.command("check")
def check(
    name_or_path: str = typer.Argument(..., help="Hand name, alias or path to a hand file."),
    allow_outside: bool = typer.Option(False, "--allow-outside", help=ALLOW_OUTSIDE_HELP),
    collision: str | None = typer.Option(None, "--collision", help=COLLISION_HELP),
) -> None:
    """Compile the hand, resolve every name, check its kinematics against Pinocchio's and what every stage
    needs (tactile regions, collision geometry, fingertips). Exit 0 when usable (warnings on stderr), 2 otherwise."""
    from t2r_toolkit.hands.check import check_hand

    try:
        spec = get_hand_spec(name_or_path, allow_outside=allow_outside, collision=collision)
    except ConfigErrors as exc:
        _report(exc.errors)
    except ConfigError as exc:
        _report([exc])
    result = check_hand(spec)
    for warning in dict.fromkeys(result.warnings):
        typer.echo(f"warning: {warning}", err=True)
    if not result.ok:
        _report(result.problems)
    facts = result.facts
    cross = facts["crosscheck"]
    fk = (f"FK = Pinocchio's within {cross['max_error_m'] * 1e3:.3f} mm at {cross['frames']} frames"
          if cross["frames"] else "FK not cross-checked")
    typer.echo(f"{spec.name}: ok ({facts['dof']} DoF, {len(facts['regions'])} tactile regions, "
               f"{facts['bodies']} bodies, {facts['geoms']} geoms; {fk})")
    fits = facts["collision_fits"]
    if fits:
        fitted = [f for f in fits if f["primitive"] != f["original"]]
        kept = [f["geom"] for f in fits if f["primitive"] == f["original"]]
        worst = max((f["deviation_m"] for f in fitted), default=0.0)
        typer.echo(f"collision: {len(fitted)} of {len(fits)} geoms as capsules or spheres (surface within "
                   f"{worst * 1e3:.1f} mm), {len(kept)} beyond {spec.collision.tolerance * 1e3:g} mm kept"
                   + (f": {', '.join(kept)}" if kept else ""))


def _report(problems: list[ConfigError]) -> None:
    for problem in problems:
        typer.echo(str(problem), err=True)
    raise typer.Exit(2)


@app.command("new")
def new(
    name: str = typer.Argument(..., help="Hand name, e.g. inspire_right."),
    urdf: Path = typer.Option(..., "--urdf", exists=False, help="The hand's URDF."),
    out: Path = typer.Option(..., "--out", help="Folder to write the plugin package into."),
    side: str = typer.Option("", "--side", help="right or left (default: guessed from the name)."),
    force: bool = typer.Option(False, "--force", help="Overwrite an existing folder."),
) -> None:
    """Scaffold a hand plugin package from a URDF: fingers, thumb, fingertips, mount, scale, collision boxes and
    tactile regions derived from the model; then `pip install ./OUT` and `t2r hands check NAME`."""
    from t2r_toolkit.hands.scaffold import scaffold_hand

    if not urdf.is_file():
        raise T2RError(f"--urdf: no such file: {urdf}")
    result = scaffold_hand(name, urdf, out, side=side or None, force=force)
    for warning in result.warnings:
        typer.echo(f"warning: {warning}", err=True)
    typer.echo(f"wrote {result.package_dir} ({len(result.joints)} actuated joints, {len(result.mimic)} mimic joints, "
               f"{len(result.tips)} fingertips, {len(result.regions)} tactile regions)")
    typer.echo("derived from the model (see the hand file's header):")
    for note in result.notes:
        typer.echo(f"  {note}")
    typer.echo(f"next: look at it with `t2r hands show {result.hand_file} --view`, then:\n"
               f"  {result.install_command}\n  t2r hands check {name}")
