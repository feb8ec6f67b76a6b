"""`t2r eval --mode free` of every teacher of a fleet's ``teachers.json`` and of both kinematic references, on the
teacher's held-out (checkpoint selection) and test demonstrations; pooled per teacher and split.

    python benchmarks/fleet_eval.py [runs/leap_four_tasks] [--out benchmarks/results/leap_four_tasks/fleet_eval.json]
"""
import argparse
import json
from pathlib import Path

from t2r_toolkit.eval.evaluate import evaluate_demo, summary_rows
from t2r_toolkit.plugins import get_plugins

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("root", type=Path, nargs="?", default=Path("runs/leap_four_tasks"), help="the fleet's output folder")
ap.add_argument("--out", type=Path, default=Path("benchmarks/results/leap_four_tasks/fleet_eval.json"))
args = ap.parse_args()
root = args.root
doc = json.loads((root / "teachers.json").read_text())
spec = get_plugins().hands.get("leap")
out = {}
for t in doc["teachers"]:
    run = root / t["run"]
    for split in ("held_out", "test"):
        files = [root / (e["path"] if isinstance(e, dict) else e) for e in t[split]]
        for name, r in (("teacher", f"teacher:{run}"), ("kinematic", "kinematic"),
                        ("kinematic:contact", "kinematic:contact")):
            rows = summary_rows([evaluate_demo(f, spec, retargeter=r, mode="free") for f in files])
            p = rows[-1]
            out.setdefault(t["name"], {}).setdefault(split, {})[name] = {
                "object_error_pct": p["object_error_pct"], "f1_pct": p["preference"]["f1_pct"],
                "completion_pct": p["completion_pct"]}
            print(t["name"], split, name, json.dumps(out[t["name"]][split][name]), flush=True)
args.out.parent.mkdir(parents=True, exist_ok=True)
args.out.write_text(json.dumps(out, indent=1) + "\n")
