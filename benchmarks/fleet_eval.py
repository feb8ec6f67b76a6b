"""`t2r eval --mode free` of every teacher of a fleet's ``teachers.json`` and of both kinematic references, on the
teacher's held-out (checkpoint selection) and test demonstrations; pooled per teacher and split.

    python benchmarks/fleet_eval.py [runs/leap_four_tasks] [--out benchmarks/results/leap_four_tasks/fleet_eval.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from teacher_repro import score  # the reproduction's scoring: pooled preference, object error, completion

from t2r_toolkit.jsonio import write_json
from t2r_toolkit.plugins import get_plugins

RETARGETERS = (("teacher", "teacher:{run}"), ("kinematic", "kinematic"), ("kinematic:contact", "kinematic:contact"))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, nargs="?", default=Path("runs/leap_four_tasks"),
                    help="the fleet's output folder (its teachers.json)")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/leap_four_tasks/fleet_eval.json"))
    args = ap.parse_args(argv)
    doc = json.loads((args.root / "teachers.json").read_text())
    hands = get_plugins().hands
    out: dict = {}
    for t in doc["teachers"]:
        spec = hands.get(t["hand"])
        for split in ("held_out", "test"):
            files = [args.root / (e["path"] if isinstance(e, dict) else e) for e in t[split]]
            for name, retargeter in RETARGETERS:
                s = score(files, spec, retargeter.format(run=args.root / t["run"]))
                row = {"object_error_pct": s["object_error_pct"], "f1_pct": s["preference"]["f1_pct"],
                       "completion_pct": s["completion_pct"]}
                out.setdefault(t["name"], {}).setdefault(split, {})[name] = row
                print(t["name"], split, name, json.dumps(row), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, out, indent=1)


if __name__ == "__main__":
    main()
