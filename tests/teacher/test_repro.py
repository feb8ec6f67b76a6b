"""``benchmarks/teacher_repro.py --dry-run``: every variant trained (tiny preset, one iteration), its final checkpoint
scored on held-out demonstrations, mean +- std over seeds and the seed-matched tactile differences in the JSON."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
from teacher_helpers import write_human_demo

REPRO = Path(__file__).resolve().parents[2] / "benchmarks" / "teacher_repro.py"


def _repro():
    spec = importlib.util.spec_from_file_location("teacher_repro", REPRO)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_dry_run_writes_every_variant_scored_on_held_out_demonstrations(tmp_path):
    repro = _repro()
    (tmp_path / "train").mkdir()
    (tmp_path / "held").mkdir()
    write_human_demo(tmp_path / "train" / "pick_cube_0.mcap", seed=0)
    write_human_demo(tmp_path / "held" / "pick_cube_5.mcap", seed=5)
    args = ["--out", str(tmp_path / "out"), "--dry-run", "--tasks", "pick:cube", "--seeds", "0", "1",
            "--demos", str(tmp_path / "train"), "--held-out", str(tmp_path / "held")]
    repro.main(args)
    doc = json.loads((tmp_path / "out" / "teacher_ablation_dry.json").read_text())
    assert doc["preset"] == "tiny" and doc["train"] == ["pick_cube_0.mcap"] and doc["held_out"] == ["pick_cube_5.mcap"]
    assert sorted(doc["runs"]) == ["full_s0", "full_s1", "hand_reference_s0", "no_curriculum_s0", "no_tactile_s0",
                                   "no_tactile_s1"]
    assert doc["equal_env_steps"] is True
    assert set(doc["baselines"]) == {"kinematic", "kinematic_contact"}
    for run in doc["runs"].values():
        t = run["training"]
        assert t["iterations"] == 1 and t["inputs"] == ["pick_cube_0"] and len(t["curriculum"]["free_fraction"]) == 1
        assert [d["demo"] for d in run["held_out"]["per_demo"]] == ["pick_cube_5"]  # scored on the held-out demo
    assert doc["runs"]["hand_reference_s0"]["training"]["settings"]["reference"] == "kinematic"
    assert doc["runs"]["no_tactile_s1"]["training"]["settings"]["tactile"] == 0.0
    assert doc["runs"]["no_curriculum_s0"]["training"]["curriculum"]["enabled"] is False
    full = doc["summary"]["full"]
    assert full["seeds"] == [0, 1] and full["f1_pct"]["n"] == 2
    values = full["object_error_pct"]["values"]
    assert full["object_error_pct"]["mean"] == pytest.approx(sum(values) / 2)
    assert full["object_error_pct"]["std"] == pytest.approx(abs(values[0] - values[1]) / 2 ** 0.5)
    assert doc["summary"]["no_curriculum"]["f1_pct"]["std"] is None  # one seed: no spread
    diff = doc["summary"]["full_minus_no_tactile"]
    assert diff["seeds"] == [0, 1]
    f, n = doc["runs"]["full_s1"]["held_out"], doc["runs"]["no_tactile_s1"]["held_out"]
    assert diff["object_error_pct"]["values"][1] == pytest.approx(f["object_error_pct"] - n["object_error_pct"])
    # started again: every run is complete, nothing is trained twice
    checkpoints = sorted(p.name for p in (tmp_path / "out" / "pick_cube" / "runs").rglob("model_*.pt"))
    repro.main(args + ["--variants", "full"])
    assert sorted(p.name for p in (tmp_path / "out" / "pick_cube" / "runs").rglob("model_*.pt")) == checkpoints
