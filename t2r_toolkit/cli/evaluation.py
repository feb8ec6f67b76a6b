"""``t2r eval``: the paper's metrics for demonstrations retargeted onto a hand."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from t2r_toolkit.cli.hands import ALLOW_OUTSIDE_HELP, COLLISION_HELP, get_hand_spec
from t2r_toolkit.cli.output import emit_json, stdout_to_stderr, table


def _fmt(x, digits: int = 1) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def _on_ray(demos, spec, replay, address: str, options: dict, say):
    from t2r_toolkit.cluster import require_ray

    require_ray()  # before the Ray-using module imports it
    from t2r_toolkit.eval.parallel import evaluate_demos_ray

    return evaluate_demos_ray(demos, spec, replay=replay, address=address,
                              say=lambda text: say(text, markup=False, highlight=False), **options)


def eval_command(
    demos: Annotated[list[Path], typer.Argument(help="Demonstration files (.mcap).")],
    hand: Annotated[str, typer.Option("--hand", help="Registered hand name or alias, or a hand file (.toml).")]
    = "leap",
    allow_outside: Annotated[bool, typer.Option("--allow-outside", help=ALLOW_OUTSIDE_HELP)] = False,
    retargeter: Annotated[str | None, typer.Option("--retargeter", help="kinematic:contact (object-aware: tips the "
                                            "human holds on the object are put on it), kinematic (the hand motion "
                                            "alone), student (the hand's shipped one), student:RUN, "
                                            "teacher:RUN or a plugin's; default: the hand's student where one "
                                            "ships that beats kinematic:contact on held-out demonstrations, else "
                                            "kinematic:contact.")] = None,
    mode: Annotated[str, typer.Option("--mode", help="tracked (object on its tracked pose) or free (physics).")]
    = "tracked",
    rate: Annotated[float, typer.Option("--rate", min=1.0, help="Evaluation rate [Hz].")] = 30.0,
    threshold: Annotated[float, typer.Option("--threshold", min=0.0, help="Region contact threshold [N].")] = 0.5,
    collision: Annotated[str | None, typer.Option("--collision", help=COLLISION_HELP)] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
    out: Annotated[Path | None, typer.Option("--out", help="Folder for metrics.json (and plots).")] = None,
    plot: Annotated[bool, typer.Option("--plot", help="Write a contact-timeline PNG per demonstration.")] = False,
    replay: Annotated[list[Path] | None, typer.Option(
        "--replay", help="The replay recording of a DEMO on the real robot (`t2r replay`), one per DEMO in order: "
                         "scores the robot's measured touch against the human's and the reconstruction.")] = None,
    ray: Annotated[str | None, typer.Option("--ray", help="Evaluate every DEMO as a Ray task on the cluster at this "
                                                          "address (auto: the running one; local: start one here). "
                                                          "Needs the ray extra.")] = None,
    batch: Annotated[int | None, typer.Option(
        "--batch", min=1, help="Reconstruct this many DEMOs together, their physics stepped in threads: faster "
                               "with idle cores, e.g. 8 (default 1: one after another). The results are the "
                               "same.")] = None,
    threads: Annotated[int | None, typer.Option(
        "--threads", min=0, help="Physics threads of a batch (default 0: every core).")] = None,
) -> None:
    """Retarget, reconstruct the robot's contacts and score them: preference alignment (vs the human's touch),
    tactile fidelity (vs a real robot's, when recorded), completion and object error (free mode)."""
    from t2r_toolkit.cli.progress import Progress
    from t2r_toolkit.errors import T2RError
    from t2r_toolkit.eval.evaluate import DEFAULT_BATCH, evaluate_demos, summary_rows
    from t2r_toolkit.jsonio import write_json

    if mode not in ("tracked", "free"):
        raise T2RError(f"--mode {mode!r}: expected tracked or free")
    if plot and out is None:
        raise T2RError("--plot needs --out DIR to write the PNGs into")
    spec = get_hand_spec(hand, allow_outside=allow_outside, collision=collision)
    if retargeter is None:
        from t2r_toolkit.retarget import default_for

        retargeter = default_for(spec)
    for path in [*demos, *(replay or [])]:
        if not path.is_file():
            raise T2RError(f"{path}: no such demonstration file")
    if ray is not None and (batch is not None or threads is not None):
        raise T2RError("--batch/--threads are for the evaluation in this process; with --ray every DEMO is a Ray "
                       "task: give one or the other")
    if replay and len(replay) != len(demos):
        raise T2RError(f"--replay: {len(replay)} replay recordings for {len(demos)} demonstrations; give one per DEMO")
    options = {"retargeter": retargeter, "mode": mode, "rate_hz": rate, "threshold": threshold}
    results = []
    with stdout_to_stderr(), Progress(unit="frames") as progress:  # stdout is for the result alone
        if ray is not None:
            results = _on_ray(demos, spec, replay, ray, options, say=progress.console.print)
        else:
            inputs = list(demos)
            if replay:  # the demonstration with the robot's streams of its replay added
                from t2r_toolkit.robot.recording import with_replay

                inputs = [with_replay(d, r) for d, r in zip(demos, replay)]
            results = evaluate_demos(
                inputs, spec, **options, batch=DEFAULT_BATCH if batch is None else batch,
                threads=0 if threads is None else threads,
                progress=lambda i: progress.task(f"[{i + 1}/{len(demos)}] {demos[i].name}").update)
        rows = summary_rows(results)
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            write_json(out / "metrics.json", {"hand": spec.name, "collision": spec.collision.geoms, "mode": mode,
                                              "retargeter": retargeter, "rows": rows})
            if plot:
                from t2r_toolkit.eval.plots import contact_timeline_png

                for r in results:
                    contact_timeline_png(out / f"{r.name}_contacts.png", r.t, r.regions, human=r.human,
                                         robot=r.robot, real=r.real, title=f"{r.name} on {r.hand} ({r.mode})")
    if as_json:
        emit_json(rows)
        return
    typer.echo(f"Preference alignment on {spec.name} ({retargeter}, {mode}): reconstructed vs human touch")
    typer.echo(table(["DEMO", "FRAMES", "F1 %", "ONSET ms", "FPR %", "PREC %", "REC %", "COMPL %", "OBJ ERR %"],
                     [(r["demo"], r["frames"], _fmt(r["preference"]["f1_pct"]), _fmt(r["preference"]["onset_ms"], 0),
                       _fmt(r["preference"]["fpr_pct"]), _fmt(r["preference"]["precision_pct"]),
                       _fmt(r["preference"]["recall_pct"]), _fmt(r["completion_pct"]), _fmt(r["object_error_pct"]))
                      for r in rows], right=tuple(range(1, 9))))
    fidelity = [r for r in rows if r["fidelity"] is not None]
    if fidelity:
        typer.echo("\nTactile fidelity: reconstructed vs the real robot's touch")
        typer.echo(table(["DEMO", "F1 %", "ONSET ms", "FPR %"],
                         [(r["demo"], _fmt(r["fidelity"]["f1_pct"]), _fmt(r["fidelity"]["onset_ms"], 0),
                           _fmt(r["fidelity"]["fpr_pct"])) for r in fidelity], right=(1, 2, 3)))
        typer.echo("\nThe real robot's touch vs the human's")
        typer.echo(table(["DEMO", "F1 %", "ONSET ms", "FPR %", "PREC %", "REC %"],
                         [(r["demo"], _fmt(r["real_vs_human"]["f1_pct"]), _fmt(r["real_vs_human"]["onset_ms"], 0),
                           _fmt(r["real_vs_human"]["fpr_pct"]), _fmt(r["real_vs_human"]["precision_pct"]),
                           _fmt(r["real_vs_human"]["recall_pct"])) for r in fidelity], right=(1, 2, 3, 4, 5)))
    last = rows[-1]
    typer.echo(f"\nretarget {last['retarget_ms']:.2f} ms/frame, reconstruct {last['reconstruct_ms']:.2f} ms/frame "
               f"(medians)")
