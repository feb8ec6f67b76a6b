"""The paper's teacher ablations at a small scale, on this CPU: final checkpoints at a fixed budget, scored on held-out
demonstrations, mean +- std over seeds.

    python benchmarks/teacher_repro.py --out runs/repro                       # pick/cube and rotate/cube, cpu preset
    python benchmarks/teacher_repro.py --out runs/repro --tasks pick:cube --seeds 0 1 2 --iterations 300
    python benchmarks/teacher_repro.py --out runs/repro_dry --dry-run         # the whole pipeline in minutes

Per task and object:

1. demonstrations by ``t2r demo synth`` (the human touch model on, its defaults), split by seed: ``--train-seeds``
   (1-4) to train on, ``--held-out-seeds`` (5-8) to score on; or ``--demos DIR --held-out DIR``;
2. the baselines, replayed freely on the held-out demonstrations: the kinematic reference from the hand motion
   alone (``kinematic``) and object-aware (``kinematic:contact``, what the teachers learn residuals on);
3. the variants (`VARIANTS`), every one with the same preset and ``--iterations`` (so the same env steps; no
   ``--until-free``): ``full`` (tactile reward + curriculum, object-aware reference), ``no_tactile`` (λ2 = 0),
   ``no_curriculum`` (free dynamics from the start), ``hand_reference`` (full, on the hand-motion reference);
   ``full`` and ``no_tactile`` for every ``--seeds`` (>= 3 for the reproduction), the others for the first;
4. every run's *final* checkpoint scored like the baselines (``t2r eval --retargeter teacher:RUN --mode free``) on
   the held-out demonstrations: no checkpoint is selected, so nothing reported was chosen on what it is
   reported on; with each run's final T_f / T per training demonstration (where its curriculum stopped);
5. per variant mean +- std over seeds (sample std, n - 1), and the seed-matched differences full - no_tactile.

Writes ``benchmarks/results/teacher_ablation_<task>_<object>.json`` (``--results`` to write elsewhere; a dry run
writes into ``--out``). A run folder that exists is resumed (or reused when complete): the script can be stopped
and started again.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from t2r_toolkit.jsonio import dumps

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
VARIANTS = {
    "full": {},
    "no_tactile": {"no_tactile": True},
    "no_curriculum": {"no_curriculum": True},
    "hand_reference": {"reference": "kinematic"},
}
SEEDED = ("full", "no_tactile")
"""Variants trained for every seed (the others for the first only)."""
METRICS = (("f1_pct", ("preference", "f1_pct")), ("precision_pct", ("preference", "precision_pct")),
           ("recall_pct", ("preference", "recall_pct")), ("onset_ms", ("preference", "onset_ms")),
           ("object_error_pct", ("object_error_pct",)), ("completion_pct", ("completion_pct",)))


def synth(folder: Path, task: str, obj: str, seeds: list[int]) -> Path:
    """``t2r demo synth`` one demonstration per seed into ``folder`` (kept when already there)."""
    folder.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        if not list(folder.glob(f"{task}_{obj}_*_{seed}.mcap")):
            subprocess.run([sys.executable, "-m", "t2r_toolkit.cli", "demo", "synth", "--task", task, "--object", obj,
                            "--seed", str(seed), "--count", "1", "--out", str(folder)], check=True)
    return folder


def score(files, spec, retargeter: str) -> dict:
    """``t2r eval --mode free`` of ``retargeter`` on ``files``: pooled preference, object error, completion."""
    from t2r_toolkit.eval.evaluate import evaluate_demo, summary_rows

    rows = summary_rows([evaluate_demo(f, spec, retargeter=retargeter, mode="free") for f in files])
    pooled = rows[-1]
    return {"preference": pooled["preference"], "object_error_pct": pooled["object_error_pct"],
            "completion_pct": pooled["completion_pct"], "success": pooled["success"],
            "per_demo": [{"demo": r["demo"], "f1_pct": r["preference"]["f1_pct"],
                          "object_error_pct": r["object_error_pct"], "completion_pct": r["completion_pct"]}
                         for r in (rows[:-1] if len(rows) > 1 else rows)]}


def pick(d: dict, path: tuple[str, ...]):
    for key in path:
        d = d[key]
    return d


def mean_std(values: list[float | None]) -> dict:
    v = np.array([x for x in values if x is not None], float)
    return {"n": len(v), "values": [float(x) for x in v],
            "mean": float(v.mean()) if len(v) else None,
            "std": float(v.std(ddof=1)) if len(v) > 1 else None}


def training_info(run: Path) -> dict:
    from t2r_toolkit.teacher.run import RunFolder

    m = RunFolder(run).manifest()
    p, s = m["progress"], m["settings"]
    return {"iterations": p["iterations_done"], "env_steps": p["env_steps"], "wall_s": p.get("wall_s"),
            "curriculum": p.get("curriculum"), "free_fraction": p.get("free_fraction"),
            "inputs": [i["name"] for i in m["inputs"]],
            "settings": {"preset": s["preset"], "tactile": s["reward"]["tactile"],
                         "curriculum": s["curriculum"]["enabled"], "reference": s["reference"], "seed": s["seed"],
                         "position_error_cap": s["reward"]["position_error_cap"],
                         "num_envs": s["env"]["num_envs"], "steps_per_env": s["ppo"]["num_steps_per_env"]}}


def train_run(spec, data, run: Path, config, name: str) -> None:
    from t2r_toolkit.teacher.run import RunFolder
    from t2r_toolkit.teacher.train import iterations_left, train

    folder = RunFolder(run)
    if folder.exists() and iterations_left(folder, config) == 0:
        return

    def progress(report):
        if (report.iteration + 1) % 10 == 0 or report.iteration + 1 == report.total:
            s = report.scalars
            print(f"[{name}] it {report.iteration + 1}/{report.total} reward {s.get('reward/total', np.nan):+.3f} "
                  f"T_f {100 * s.get('curriculum/free_fraction', 0):.0f}% {report.seconds_per_iteration:.1f} s/it",
                  file=sys.stderr, flush=True)

    train(spec, folder.data() if folder.exists() else data, config, run, resume=folder.exists(), progress=progress)


def runs_of(variants, seeds) -> list[tuple[str, int]]:
    return [(v, s) for v in variants for s in (seeds if v in SEEDED else seeds[:1])]


def summarise(runs: dict) -> dict:
    """Per variant mean +- std of every metric over its seeds; seed-matched full - no_tactile differences."""
    out = {}
    by_variant: dict[str, list[dict]] = {}
    for info in runs.values():
        by_variant.setdefault(info["variant"], []).append(info)
    for variant, infos in by_variant.items():
        infos.sort(key=lambda i: i["seed"])
        out[variant] = {"seeds": [i["seed"] for i in infos],
                        "env_steps": sorted({i["training"]["env_steps"] for i in infos}),
                        **{m: mean_std([pick(i["held_out"], path) for i in infos]) for m, path in METRICS}}
    full = {i["seed"]: i for i in by_variant.get("full", [])}
    ablated = {i["seed"]: i for i in by_variant.get("no_tactile", [])}
    pairs = sorted(full.keys() & ablated.keys())
    diffs = {}
    for m, path in METRICS:
        values = [pick(full[s]["held_out"], path) - pick(ablated[s]["held_out"], path) for s in pairs
                  if pick(full[s]["held_out"], path) is not None and pick(ablated[s]["held_out"], path) is not None]
        diffs[m] = mean_std(values)
    out["full_minus_no_tactile"] = {"seeds": pairs, **diffs}
    return out


def repro_task(args, task: str, obj: str, spec) -> dict:
    from t2r_toolkit.teacher.config import preset
    from t2r_toolkit.teacher.data import demo_files, teacher_data_from_demos

    base = args.out / f"{task}_{obj}"
    train_dir = args.demos or synth(base / "demos" / "train", task, obj, args.train_seeds)
    held_dir = args.held_out or synth(base / "demos" / "held_out", task, obj, args.held_out_seeds)
    train_files, held_files = demo_files(train_dir), demo_files(held_dir)
    results_path = args.results or (RESULTS / f"teacher_ablation_{task}_{obj}.json")
    results = json.loads(results_path.read_text()) if results_path.is_file() else {}
    results.update({"benchmark": "teacher_ablation", "task": task, "object": obj, "hand": spec.name,
                    "preset": args.preset, "iterations": args.iterations, "cpu_count": os.cpu_count(),
                    "train": [f.name for f in train_files], "held_out": [f.name for f in held_files],
                    "protocol": "final checkpoint at a fixed budget (equal env steps), free dynamics, scored on the "
                                "held-out demonstrations; no checkpoint selection"})
    for key, retargeter in (("kinematic", "kinematic"), ("kinematic_contact", "kinematic:contact")):
        if key not in results.get("baselines", {}) or not args.eval_only:
            results.setdefault("baselines", {})[key] = score(held_files, spec, retargeter)
            print(task, obj, retargeter, json.dumps(results["baselines"][key]["preference"]), file=sys.stderr)
    data = {}
    runs = results.setdefault("runs", {})
    for variant, seed in runs_of(args.variants, args.seeds):
        name = f"{variant}_s{seed}"
        run = base / "runs" / name
        config = preset(args.preset, iterations=args.iterations, seed=seed, **VARIANTS[variant])
        if not args.eval_only:
            if config.reference not in data and not (run / "manifest.json").is_file():
                data[config.reference] = teacher_data_from_demos(train_files, spec, task=task, object=obj,
                                                                 rate_hz=config.env.rate_hz,
                                                                 reference=config.reference)
            t0 = time.monotonic()
            train_run(spec, data.get(config.reference), run, config, name)
            print(f"[{name}] trained ({time.monotonic() - t0:.0f} s this call)", file=sys.stderr)
        runs[name] = {"variant": variant, "seed": seed, "run": str(run), "training": training_info(run),
                      "held_out": score(held_files, spec, f"teacher:{run}")}
        print(name, json.dumps(runs[name]["held_out"]["preference"]), runs[name]["held_out"]["object_error_pct"],
              file=sys.stderr)
        results["summary"] = summarise(runs)
        results_path.parent.mkdir(parents=True, exist_ok=True)
        results_path.write_text(dumps(results, indent=2) + "\n")
    steps = {info["training"]["env_steps"] for info in runs.values()}
    results["equal_env_steps"] = len(steps) == 1
    results["summary"] = summarise(runs)
    results_path.write_text(dumps(results, indent=2) + "\n")
    return results


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="folder for the demonstrations and the run folders")
    ap.add_argument("--tasks", nargs="+", default=["pick:cube", "rotate:cube"], help="task:object ...")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds (full, no_tactile)")
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--train-seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--held-out-seeds", type=int, nargs="+", default=[5, 6, 7, 8])
    ap.add_argument("--demos", type=Path, help="training demonstrations (one task; instead of synthesizing)")
    ap.add_argument("--held-out", type=Path, help="held-out demonstrations (with --demos)")
    ap.add_argument("--results", type=Path, help="the JSON to write (default: benchmarks/results/...)")
    ap.add_argument("--eval-only", action="store_true", help="score the existing runs again, train nothing")
    ap.add_argument("--dry-run", action="store_true",
                    help="the tiny preset, 1 iteration, 1 training and 1 held-out demonstration, results in --out")
    args = ap.parse_args(argv)
    if (args.demos is None) != (args.held_out is None):
        ap.error("--demos and --held-out go together")
    if args.demos is not None and len(args.tasks) != 1:
        ap.error("--demos/--held-out are one task's: give one --tasks entry")
    if args.dry_run:
        args.preset, args.iterations = "tiny", 1
        args.train_seeds, args.held_out_seeds = args.train_seeds[:1], args.held_out_seeds[:1]
        if args.results is None:
            args.results = args.out / "teacher_ablation_dry.json"
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from t2r_toolkit.plugins import get_plugins

    spec = get_plugins().hands.get("leap")
    args.out.mkdir(parents=True, exist_ok=True)
    results = args.results
    from t2r_toolkit.tasks import get_task

    for entry in args.tasks:
        task, _, obj = entry.partition(":")
        obj = get_task(task).object_config(obj or None)[0]
        if results is not None and len(args.tasks) > 1:
            args.results = results.with_name(f"{results.stem}_{task}_{obj}{results.suffix}")
        repro_task(args, task, obj, spec)


if __name__ == "__main__":
    main()
