"""The tables and curves of ``docs/teacher.md``'s reproduction, drawn from ``benchmarks/teacher_repro.py``'s JSON.

    python benchmarks/teacher_repro_report.py benchmarks/results/teacher_ablation_pick_cube.json \\
        benchmarks/results/teacher_ablation_rotate_cube.json --figures docs/img

Prints, per result file, Markdown: the two kinematic baselines; every variant's mean +- std (sample std, n - 1)
over its seeds of the held-out metrics and where its curriculum stopped (final T_f / T per training demonstration);
the seed-matched differences full - no_tactile; and every run on its own. With ``--figures DIR`` it draws each
task's training curves (every run's ``curves.jsonl``, found through the run folder the JSON names) into
``DIR/teacher_repro_<task>_<object>.png``. Nothing is computed that the JSON does not hold, except the curves.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

METRICS = (("f1_pct", "F1 %"), ("precision_pct", "precision %"), ("recall_pct", "recall %"),
           ("onset_ms", "onset error ms"), ("object_error_pct", "object error %"), ("completion_pct", "completion %"))
CURVE_KEYS = ("reward/total", "reward/tactile", "metrics/contact_mismatch", "metrics/position_error_mm",
              "curriculum/free_fraction")


def fmt(stat: dict) -> str:
    """``mean +- std (n)`` of a `teacher_repro.mean_std` entry."""
    if stat["mean"] is None:
        return "n/a"
    if stat["std"] is None:
        return f"{stat['mean']:.1f} (n={stat['n']})"
    return f"{stat['mean']:.1f} ± {stat['std']:.1f} (n={stat['n']})"


def value(x) -> str:
    return "n/a" if x is None else f"{x:.1f}"


def baseline_row(name: str, b: dict) -> str:
    p = b["preference"]
    return (f"| `{name}` | {value(p['f1_pct'])} | {value(p['precision_pct'])} | {value(p['recall_pct'])} | "
            f"{value(p['onset_ms'])} | {value(b['object_error_pct'])} | {value(b['completion_pct'])} | - |")


def free_fractions(run: dict) -> list[float]:
    return [float(x) for x in (run["training"].get("free_fraction") or [])]


def report(results: dict) -> str:
    """The Markdown for one result file."""
    runs, summary = results["runs"], results["summary"]
    head = "| | " + " | ".join(label for _, label in METRICS) + " | final T_f / T |"
    rule = "|" + "---|" * (len(METRICS) + 2)
    steps = ", ".join(str(s) for s in sorted({r["training"]["env_steps"] for r in runs.values()}))
    title = (f"#### {results['task']} / {results['object']} ({results['hand']}, `{results['preset']}` preset, "
             f"{results['iterations']} iterations = {steps} env steps per run; held out: "
             f"{', '.join(results['held_out'])})")
    lines = [title, "",
             "Mean ± std over seeds, final checkpoints, free dynamics, held-out demonstrations:", "", head, rule]
    for key, name in (("kinematic", "kinematic"), ("kinematic_contact", "kinematic:contact")):
        if key in results.get("baselines", {}):
            lines.append(baseline_row(name, results["baselines"][key]))
    for variant, s in summary.items():
        if variant == "full_minus_no_tactile":
            continue
        tf = [np.mean(free_fractions(r)) for r in runs.values() if r["variant"] == variant and free_fractions(r)]
        tf_text = f"{np.mean(tf):.2f}" if tf else "n/a"
        lines.append(f"| {variant} (seeds {', '.join(map(str, s['seeds']))}) | "
                     + " | ".join(fmt(s[m]) for m, _ in METRICS) + f" | {tf_text} |")
    d = summary.get("full_minus_no_tactile", {})
    if d.get("seeds"):
        lines += ["", f"Seed-matched full - no_tactile (seeds {', '.join(map(str, d['seeds']))}):", "",
                  "| | " + " | ".join(label for _, label in METRICS) + " |", "|" + "---|" * (len(METRICS) + 1),
                  "| per seed | " + " | ".join(", ".join(f"{v:+.1f}" for v in d[m]["values"]) or "n/a"
                                            for m, _ in METRICS) + " |",
                  "| mean ± std | " + " | ".join(fmt(d[m]) for m, _ in METRICS) + " |"]
    lines += ["", "Every run:", "", "| run | " + " | ".join(label for _, label in METRICS)
              + " | T_f / T per training demo | curriculum stopped by | wall s |", "|" + "---|" * (len(METRICS) + 4)]
    for name, r in sorted(runs.items()):
        h, p, c = r["held_out"], r["held_out"]["preference"], r["training"].get("curriculum") or {}
        metrics = [p["f1_pct"], p["precision_pct"], p["recall_pct"], p["onset_ms"], h["object_error_pct"],
                   h["completion_pct"]]
        lines.append(f"| {name} | " + " | ".join(value(v) for v in metrics)
                     + f" | {', '.join(f'{x:.2f}' for x in free_fractions(r)) or 'n/a'} | "
                       f"{c.get('stopped_by', 'n/a')} | {value(r['training'].get('wall_s'))} |")
    return "\n".join(lines) + "\n"


def figure(results: dict, out_dir: Path, root: Path) -> Path | None:
    """Every run's training curves, one colour per run."""
    from t2r_toolkit.teacher.plots import curves_png

    curves = {}
    for name, r in sorted(results["runs"].items()):
        path = Path(r["run"])
        path = path if path.is_absolute() else root / path
        if (path / "curves.jsonl").is_file():
            curves[name] = [json.loads(line) for line in (path / "curves.jsonl").read_text().splitlines() if line]
    if not curves:
        return None
    out = out_dir / f"teacher_repro_{results['task']}_{results['object']}.png"
    return curves_png(out, curves, CURVE_KEYS,
                      title=f"{results['task']} / {results['object']}: training curves of every run (fixed budget)")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path, nargs="+", help="teacher_ablation_<task>_<object>.json files")
    ap.add_argument("--figures", type=Path, help="folder for the curve figures")
    ap.add_argument("--root", type=Path, default=Path.cwd(), help="where the JSON's relative run paths start")
    args = ap.parse_args(argv)
    for path in args.results:
        results = json.loads(path.read_text())
        print(report(results))
        if args.figures is not None:
            args.figures.mkdir(parents=True, exist_ok=True)
            drawn = figure(results, args.figures, args.root)
            print(f"![{results['task']} / {results['object']} curves]({drawn})\n" if drawn else "(no curves found)\n")


if __name__ == "__main__":
    main()
