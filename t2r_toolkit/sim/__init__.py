"""Simulation: scene assembly and the one hand + object simulation every stage that simulates uses.

- `scene`: `new_scene` (the toolkit's physics options), `attach_hand` (a hand on a floating base);
- `reconstruct`: `Reconstructor`, contact reconstruction of a retargeted trajectory with the tracked object;
- `batch`: `BatchReconstructor`, many demonstrations' reconstructions at once in `mujoco.batch` threads.
"""
