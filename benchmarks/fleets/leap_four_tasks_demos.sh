#!/usr/bin/env bash
# The demonstrations of benchmarks/fleets/leap_four_tasks.toml, split by seed: 1-4 train, 5-6 held-out (drawer: 5 and 9), 7-8 test.
# Run from the project's top folder; each task's default style (pick, rotate, drawer: pinch; wipe: tripod), the
# human touch model on (its defaults). Existing files are overwritten with the same demonstrations (same seeds).
set -euo pipefail
T2R=${T2R:-t2r}
for pair in pick:cube pick:cylinder rotate:cube wipe:eraser drawer:bar; do
  task=${pair%%:*}
  object=${pair##*:}
  out=demos/leap_four_tasks/${task}_${object}
  $T2R demo synth --task "$task" --object "$object" --seed 1 --count 4 --out "$out/train"
  $T2R demo synth --task "$task" --object "$object" --seed 5 --count 1 --out "$out/held_out"
  # drawer seed 6: the scripted human's pinch misses the bar in all 4 attempts (61 %), so drawer holds out seed 9
  held=6; [ "$task" = drawer ] && held=9
  $T2R demo synth --task "$task" --object "$object" --seed "$held" --count 1 --out "$out/held_out"
  $T2R demo synth --task "$task" --object "$object" --seed 7 --count 2 --out "$out/test"
done
# a size no teacher trains on (1.33x the cube): distillation's held-out object size (benchmarks/distill_table.py)
$T2R demo synth --task pick --object large_cube --seed 7 --count 2 --out demos/leap_four_tasks/pick_large_cube/test
