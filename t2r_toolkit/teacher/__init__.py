"""Stage 1 of Touch2Robot: one RL teacher per object, tactile-guided residual PPO with the guided-to-free curriculum.

- `config`: presets (``paper``, ``cpu``, ``tiny``), reward scales, observation groups, curriculum, PPO;
- `data`: `TeacherData`, the frozen input, built from demonstrations (`teacher_data_from_demos`);
- `env`: `TeacherEnv`, rsl-rl's `VecEnv`; `rewards`, `curriculum`: its parts; `physics`: its N simulations on
  `mujoco.batch.Batch` or (``--backend warp``, `physics_warp`) MuJoCo Warp's worlds;
- `train`: `teach` / `train`, rsl-rl's `OnPolicyRunner` into a run folder (`run`: folder, manifest, resume checks);
- `policy`: `Teacher.load(run)`, free-dynamics rollouts; `export`: `export_rollouts` for distillation;
- `select`: a checkpoint chosen by object tracking on held-out demonstrations (`select_checkpoint`);
- `fleet`: a fleet file of runs trained in turn, resumable, and the manifest of the selected ones (``teachers.json``).

See ``docs/teacher.md``.
"""

from t2r_toolkit.teacher.config import PRESETS, TeacherConfig, preset
from t2r_toolkit.teacher.data import DemoReference, TeacherData, TeacherDataError, teacher_data_from_demos

__all__ = [
    "PRESETS",
    "DemoReference",
    "TeacherConfig",
    "TeacherData",
    "TeacherDataError",
    "preset",
    "teacher_data_from_demos",
]
