"""Distillation (paper §III-B): every teacher of a hand into one causal, real-time retargeter for every object.

    t2r distill --hand leap --teachers runs/leap_four_tasks/teachers.json --out runs/student --preset cpu
    t2r eval demos/... --hand leap --retargeter student:runs/student --mode free

Modules, in data-flow order: `config` (settings and presets), `geometry` (the PointNet feature and its
pretraining), `features` (one input row), `dataset` (teacher rollouts with paired noise), `model` (the causal
Transformer), `train` (the run folder, early stopping, resume), `retargeter` (``student`` / ``student:RUN``).
"""
