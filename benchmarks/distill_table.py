"""The paper's Table V in simulation: teachers, students and their ablations, and the kinematic references, in free
dynamics on demonstrations no model trained or selected on.

    python benchmarks/distill_table.py --teachers runs/leap_four_tasks/teachers.json --runs runs/students

1. students (`t2r distill --preset cpu`, resumed or reused when their folder exists): ``student`` for every
   ``--seeds`` (>= 3 for the table), ``no_geometry`` and ``no_contact_head`` for the first seed;
2. evaluation sets: each teacher's ``test`` demonstrations (seeds the fleet never trained or selected on) and
   ``--unseen`` (an object size no teacher trained on; no teacher can run there, a teacher is per object);
3. every method through ``t2r eval --mode free --json``: object error (% of the demonstrated motion), F1 against
   the human's touch, completion, retarget ms per frame (the whole push: IK + network);
4. per method the mean over demonstrations; student rows mean +- std (n - 1) over training seeds.

Writes ``benchmarks/results/distill_table.json`` with every demonstration's row.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from t2r_toolkit.jsonio import dumps

ROOT = Path(__file__).resolve().parents[1]
METRICS = ("object_error_pct", "f1_pct", "completion_pct", "retarget_ms")
VARIANTS = {"student": [], "no_geometry": ["--no-geometry"], "no_contact_head": ["--no-contact-head"],
            "finetune_geometry": ["--finetune-geometry"]}


def t2r(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "t2r_toolkit", *args], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})


def train(runs: Path, teachers: Path, name: str, flags: list[str], seed: int, preset: str,
          data: Path | None = None) -> Path:
    out = runs / f"{name}_s{seed}"
    manifest = out / "manifest.json"
    if manifest.is_file() and json.loads(manifest.read_text())["progress"].get("done"):
        return out
    args = ["distill", "--hand", "leap", "--teachers", str(teachers), "--out", str(out), "--preset", preset,
            "--seed", str(seed), *flags] + (["--resume"] if manifest.is_file() else []) \
        + (["--data", str(data)] if data is not None else [])
    t0 = time.perf_counter()
    r = t2r(*args)
    if r.returncode != 0:
        raise SystemExit(f"t2r {' '.join(args)} failed:\n{r.stderr[-2000:]}")
    print(f"{out.name}: {r.stdout.strip()} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return out


def evaluate(files: list[str], retargeter: str) -> list[dict]:
    r = t2r("eval", *files, "--hand", "leap", "--retargeter", retargeter, "--mode", "free", "--json")
    if r.returncode != 0:
        raise SystemExit(f"t2r eval --retargeter {retargeter} failed:\n{r.stderr[-2000:]}")
    rows = json.loads(r.stdout)
    return [{"demo": row["demo"], "object_error_pct": row["object_error_pct"],
             "f1_pct": row["preference"]["f1_pct"], "completion_pct": row["completion_pct"],
             "retarget_ms": row["retarget_ms"]} for row in rows]


def mean(rows: list[dict]) -> dict:
    return {m: float(np.nanmean([r[m] for r in rows])) if rows else None for m in METRICS}


def over_seeds(means: list[dict]) -> dict:
    out = {}
    for m in METRICS:
        values = np.array([x[m] for x in means], float)
        out[m] = {"mean": float(values.mean()), "std": float(values.std(ddof=1)) if len(values) > 1 else None,
                  "n": len(values), "values": values.tolist()}
    return out


PAPER = {"teachers": (8.64, 73.70), "student": (18.05, 65.46), "no_geometry": (24.43, 51.86),
         "no_contact_head": (24.03, 52.73)}
"""The paper's Table V: object error %, F1 %."""


def markdown(summary: dict, scope: str) -> str:
    """The table of one scope (``test`` or ``unseen_size``) as docs/distillation.md shows it."""
    def cell(v, key):
        if v is None:
            return "-"
        x = v[key]
        if isinstance(x, dict):
            return f"{x['mean']:.1f} +- {x['std']:.1f}" if x["std"] is not None else f"{x['mean']:.1f}"
        return "-" if x is None else f"{x:.1f}"

    lines = ["| method | object error % | F1 % | completion % | retarget ms/frame | paper (err / F1) |",
             "|---|---|---|---|---|---|"]
    for name, v in summary[scope].items():
        paper = PAPER.get(name)
        lines.append(f"| {name} | {cell(v, 'object_error_pct')} | {cell(v, 'f1_pct')} | {cell(v, 'completion_pct')} "
                     f"| {cell(v, 'retarget_ms')} | {f'{paper[0]} / {paper[1]}' if paper else '-'} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--teachers", type=Path, default=ROOT / "runs/leap_four_tasks/teachers.json")
    ap.add_argument("--runs", type=Path, default=ROOT / "runs/students")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--unseen", type=Path, default=ROOT / "demos/leap_four_tasks/pick_large_cube/test")
    ap.add_argument("--jobs", type=int, default=2, help="trainings and evaluations run in parallel")
    ap.add_argument("--results", type=Path, default=ROOT / "benchmarks/results/distill_table.json")
    args = ap.parse_args()
    from t2r_toolkit.teacher.fleet import load_teachers

    teachers = load_teachers(args.teachers)
    # the first student rolls the teachers out; every other run trains on that same data (its own seed)
    first = train(args.runs, args.teachers, "student", [], args.seeds[0], args.preset)
    data = first / "student_data.npz"
    jobs = [("student", [], seed) for seed in args.seeds[1:]] + \
        [(name, VARIANTS[name], args.seeds[0]) for name in ("no_geometry", "no_contact_head", "finetune_geometry")]
    with ThreadPoolExecutor(args.jobs) as pool:
        done = list(pool.map(lambda j: (j[0], train(args.runs, args.teachers, *j, args.preset, data)), jobs))
    students: dict[str, list[Path]] = {name: [] for name in VARIANTS}
    students["student"].append(first)
    for name, path in done:
        students[name].append(path)
    sets = {t["name"]: t["test"] for t in teachers}
    unseen = sorted(str(p) for p in args.unseen.glob("*.mcap"))
    if unseen:
        sets["unseen_size"] = unseen
    rows: dict = {}
    tasks = []
    for set_name, files in sets.items():
        teacher = next((t for t in teachers if t["name"] == set_name), None)
        methods = ([("teacher", f"teacher:{teacher['checkpoint']}")] if teacher is not None else []) + \
            [(ref, ref) for ref in ("kinematic", "kinematic:contact")] + \
            [(run.name, f"student:{run}") for runs in students.values() for run in runs]
        tasks += [(set_name, key, files, name) for key, name in methods]
    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda t: (t[0], t[1], evaluate(t[2], t[3])), tasks))
    for set_name, key, per_demo in results:
        rows.setdefault(set_name, {})[key] = per_demo
    for set_name, per in rows.items():
        print(f"{set_name}: " + "; ".join(f"{k} F1 {mean(v)['f1_pct']:.1f} err {mean(v)['object_error_pct']:.1f}"
                                          for k, v in per.items()), flush=True)
    summary = {}
    for scope, names in (("test", [s for s in sets if s != "unseen_size"]), ("unseen_size", ["unseen_size"])):
        names = [n for n in names if n in rows]
        if not names:
            continue
        pooled = lambda key: [r for n in names for r in rows[n].get(key, [])]  # noqa: E731
        table = {"teachers": mean(pooled("teacher")) if scope == "test" else None,
                 "kinematic": mean(pooled("kinematic")), "kinematic:contact": mean(pooled("kinematic:contact"))}
        for name, runs in students.items():
            table[name] = over_seeds([mean(pooled(run.name)) for run in runs])
        summary[scope] = table
    doc = {"teachers": str(args.teachers), "seeds": args.seeds, "preset": args.preset,
           "sets": {k: [Path(f).name for f in v] for k, v in sets.items()},
           "students": {k: [str(p) for p in v] for k, v in students.items()}, "summary": summary, "rows": rows}
    args.results.write_text(dumps(doc, indent=2) + "\n")
    for scope in summary:
        print(f"\n{scope}:\n{markdown(summary, scope)}")
    print(f"-> {args.results}")


if __name__ == "__main__":
    main()
