"""A small-scale reproduction of the paper's teacher results on synthetic pick, on this CPU.

    python benchmarks/teacher_repro.py --out runs/repro [--demos DIR] [--iterations 300]
                                       [--variants full no_tactile no_curriculum] [--eval-only]

1. demonstrations: ``--demos``, or ``t2r demo synth --task pick --object cube --seed 1 --count 4``;
2. the baselines: the kinematic references replayed in free dynamics (``t2r eval --mode free``), from the hand
   motion alone (``kinematic``) and object-aware (``kinematic:contact``, the reference the teachers learn on);
3. one teacher per variant with the ``cpu`` preset: ``full`` (tactile reward + curriculum), ``no_tactile``
   (λ2 = 0), ``no_curriculum`` (free dynamics from the start), ``no_tactile_no_curriculum`` (both: the tactile
   ablation without the curriculum); a run folder that exists is resumed or reused;
4. every teacher scored like the baseline (``t2r eval --retargeter teacher:RUN --mode free``): preference-alignment
   F1 against the human's touch, object-motion error, completion;
5. the curriculum comparison as in the paper's figure: each variant's checkpoints rolled out on the complete
   demonstrations in free dynamics, mean episode reward (the full reward, λ2 = 1, for every variant) against
   simulator steps.

Writes ``benchmarks/results/teacher_repro.json`` and ``docs/teacher_curves.png`` (+ the same PNG in --out);
``--task rotate --object cube`` (any task and object) writes ``teacher_repro_rotate_cube.json`` and
``teacher_curves_rotate_cube.png`` beside them.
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

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "teacher_repro.json"
PNG = ROOT / "docs" / "teacher_curves.png"
VARIANTS = {"full": {}, "no_tactile": {"no_tactile": True}, "no_curriculum": {"no_curriculum": True},
            "no_tactile_no_curriculum": {"no_tactile": True, "no_curriculum": True}}


def synth(out: Path, count: int, task: str = "pick", object: str = "cube") -> Path:
    demos = out / "demos"
    if not list(demos.glob("*.mcap")):
        subprocess.run([sys.executable, "-m", "t2r_toolkit.cli", "demo", "synth", "--task", task, "--object", object,
                        "--seed", "1", "--count", str(count), "--out", str(demos)], check=True)
    return demos


def score(evaluations) -> dict:
    from t2r_toolkit.eval.evaluate import summary_rows

    rows = summary_rows(evaluations)
    pooled = rows[-1]
    return {"preference": pooled["preference"], "object_error_pct": pooled["object_error_pct"],
            "completion_pct": pooled["completion_pct"], "success": pooled["success"],
            "per_demo": [{"demo": r["demo"], "f1_pct": r["preference"]["f1_pct"], "object_error_pct":
                          r["object_error_pct"], "completion_pct": r["completion_pct"]} for r in rows[:-1]]}


def evaluate_all(files, spec, retargeter: str) -> dict:
    from t2r_toolkit.eval.evaluate import evaluate_demo

    return score([evaluate_demo(f, spec, retargeter=retargeter, mode="free") for f in files])


def train_variant(name: str, demos: Path, run: Path, iterations: int, seed: int, task: str = "pick") -> None:
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.teacher.config import preset
    from t2r_toolkit.teacher.run import RunFolder
    from t2r_toolkit.teacher.train import teach

    spec = get_plugins().hands.get("leap")
    config = preset("cpu", iterations=iterations, seed=seed, **VARIANTS[name])
    folder = RunFolder(run)
    done = folder.manifest()["progress"]["iterations_done"] if folder.exists() else 0
    if done >= iterations:
        return
    t0 = time.monotonic()

    def progress(report):
        if (report.iteration + 1) % 10 == 0 or report.iteration + 1 == report.total:
            s = report.scalars
            print(f"[{name}] it {report.iteration + 1}/{report.total} reward {s.get('reward/total', np.nan):+.3f} "
                  f"T_f {100 * s.get('curriculum/free_fraction', 0):.0f}% {report.seconds_per_iteration:.1f} s/it",
                  file=sys.stderr, flush=True)

    teach(spec, demos, out=run, config=config, task=task, resume=folder.exists(), progress=progress)
    print(f"[{name}] trained in {time.monotonic() - t0:.0f} s", file=sys.stderr)


def training_info(run: Path) -> dict:
    """What the run folder's manifest says about its training."""
    from t2r_toolkit.teacher.run import RunFolder

    manifest = RunFolder(run).manifest()
    settings = manifest["settings"]
    return {"iterations": manifest["progress"]["iterations_done"], "env_steps": manifest["progress"]["env_steps"],
            "wall_s": manifest["progress"]["wall_s"], "free_fraction": manifest["progress"].get("free_fraction"),
            "settings": {"tactile": settings["reward"]["tactile"], "curriculum": settings["curriculum"]["enabled"],
                         "num_envs": settings["env"]["num_envs"],
                         "steps_per_env": settings["ppo"]["num_steps_per_env"]}}


def checkpoint_curve(run: Path, reward_cfg) -> list[dict]:
    """Mean episode reward of every checkpoint on the complete demonstrations, free dynamics, the full reward."""
    from t2r_toolkit.teacher.policy import Teacher
    from t2r_toolkit.teacher.run import RunFolder

    folder = RunFolder(run)
    out = []
    for it, path in folder.checkpoints():
        teacher = Teacher.load(run, path)
        teacher.config = teacher.config.model_copy(update={"reward": reward_cfg})  # score every variant alike
        rollouts = teacher.rollouts()
        state = json.loads(RunFolder.env_state_path(path).read_text())
        steps_per_it = teacher.config.env.num_envs * teacher.config.ppo.num_steps_per_env
        out.append({"it": it, "env_steps": (it + 1) * steps_per_it,
                    "episode_reward": float(np.mean([r.reward.sum() for r in rollouts])),
                    "step_reward": float(np.mean([r.reward[1:].mean() for r in rollouts])),
                    "free_fraction": float(np.mean(np.asarray(state["curriculum"]["free_until"])
                                                   / (np.asarray(state["curriculum"]["lengths"]) - 1)))})
    return out


def zero_residual_reward(spec, files, demos) -> float:
    """The kinematic reference's mean episode reward (zero residual, free dynamics, the full reward): the level a
    teacher's checkpoint curve has to rise above."""
    import torch

    from t2r_toolkit.teacher.config import CurriculumConfig, preset
    from t2r_toolkit.teacher.curriculum import GuidedToFree
    from t2r_toolkit.teacher.data import TeacherData
    from t2r_toolkit.teacher.env import TeacherEnv

    cached = sorted(Path(demos).parent.glob("runs/*/teacher_data.npz"))
    from t2r_toolkit.teacher.data import teacher_data_from_demos

    data = TeacherData.load(cached[0]) if cached else teacher_data_from_demos(files, spec)
    env = TeacherEnv(spec, data, preset("cpu"), num_envs=len(data.demos), random_start=False,
                     curriculum=GuidedToFree(data.lengths, CurriculumConfig(enabled=False)))
    total = np.zeros(env.num_envs)
    for k in range(1, int(data.lengths.max())):
        env.step(torch.zeros(env.num_envs, env.num_actions))
        total += np.where(env.last.frame == k, env.last.reward, 0.0)
    return float(total.mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--demos", type=Path)
    ap.add_argument("--count", type=int, default=4)
    ap.add_argument("--task", default="pick")
    ap.add_argument("--object", default="cube")
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--eval-only", action="store_true")
    ap.add_argument("--tag", default="", help="suffix of the variants' names and run folders (e.g. _400)")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from t2r_toolkit.plugins import get_plugins
    from t2r_toolkit.teacher.config import RewardConfig
    from t2r_toolkit.teacher.data import demo_files
    from t2r_toolkit.teacher.plots import curves_png
    from t2r_toolkit.teacher.run import RunFolder

    args.out.mkdir(parents=True, exist_ok=True)
    demos = args.demos or synth(args.out, args.count, args.task, args.object)
    results_path, png = RESULTS, PNG
    if (args.task, args.object) != ("pick", "cube"):  # other tasks beside the pick results, not over them
        suffix = f"_{args.task}_{args.object}"
        results_path = RESULTS.with_name(f"teacher_repro{suffix}.json")
        png = PNG.with_name(f"teacher_curves{suffix}.png")
    files = demo_files(demos)
    spec = get_plugins().hands.get("leap")
    results = json.loads(results_path.read_text()) if results_path.is_file() else {}
    results.update({"benchmark": "teacher_repro", "task": args.task, "object": args.object, "hand": spec.name,
                    "demos": [f.name for f in files], "preset": "cpu", "cpu_count": os.cpu_count()})
    results.pop("iterations", None)
    for key, retargeter in (("kinematic_free", "kinematic"), ("kinematic_contact_free", "kinematic:contact")):
        if key not in results or not args.eval_only:
            results[key] = evaluate_all(files, spec, retargeter)
            print(retargeter, json.dumps(results[key]["preference"]), file=sys.stderr)
    variants = results.setdefault("variants", {})
    if "zero_residual_episode_reward" not in results or not args.eval_only:
        results["zero_residual_episode_reward"] = zero_residual_reward(spec, files, demos)
    for variant in args.variants:
        name = variant + args.tag
        run = args.out / "runs" / name
        info = variants.get(name, {})
        if not args.eval_only:
            train_variant(variant, demos, run, args.iterations, args.seed, args.task)
        info["training"] = training_info(run)
        info["teacher_free"] = evaluate_all(files, spec, f"teacher:{run}")
        info["checkpoints"] = checkpoint_curve(run, RewardConfig())
        # model selection on the training demonstrations: the checkpoint with the best free episode reward
        best = max(info["checkpoints"], key=lambda c: c["episode_reward"])
        path = run / f"model_{best['it']}.pt"
        info["best_checkpoint"] = {"it": best["it"], "episode_reward": best["episode_reward"],
                                   **evaluate_all(files, spec, f"teacher:{path}")}
        variants[name] = info
        print(name, json.dumps(info["teacher_free"]["preference"]), info["teacher_free"]["object_error_pct"],
              file=sys.stderr)
        results_path.write_text(json.dumps(results, indent=2) + "\n")
    # figure: training reward per step (as logged) and the free-dynamics checkpoint evaluation
    # (the untagged variants only: other seeds and budgets are in the JSON)
    shown = [name for name in VARIANTS if name in variants]
    train_rows = {name: RunFolder(args.out / "runs" / name).curves() for name in shown
                  if RunFolder(args.out / "runs" / name).exists()}
    ckpt_rows = {f"{name} (free eval)": [{"env_steps": c["env_steps"], "episode_reward (free, full reward)":
                                          c["episode_reward"]} for c in variants[name].get("checkpoints", [])]
                 for name in shown}
    last = max((c["env_steps"] for info in variants.values() for c in info.get("checkpoints", [])), default=1)
    level = results["zero_residual_episode_reward"]
    ckpt_rows["kinematic reference (zero residual)"] = [
        {"env_steps": x, "episode_reward (free, full reward)": level} for x in (0, last)]
    for rows in train_rows.values():
        for row in rows:
            row["training reward/step"] = row.get("reward/total")
    curves_png(args.out / "teacher_curves.png", {**train_rows, **ckpt_rows},
               keys=("training reward/step", "episode_reward (free, full reward)", "reward/tactile",
                     "curriculum/free_fraction", "metrics/position_error_mm"), x_key="env_steps",
               title=f"synthetic {args.task} ({args.object}), LEAP, cpu preset: teacher variants")
    png.parent.mkdir(exist_ok=True)
    png.write_bytes((args.out / "teacher_curves.png").read_bytes())
    results_path.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
