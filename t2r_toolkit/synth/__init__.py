"""The synthetic demonstrator: a simulated person performs the tasks wearing the gloves (``docs/synthetic-demonstrator.md``).

Its recordings look to every later stage like real ones: MANUS hand motion (~90 Hz), Juqiao taxels (100 Hz),
FoundationPose object poses (30 Hz), each on its own clock with its own noise, in the demonstration format.

    from t2r_toolkit.synth import synthesize
    result = synthesize("pick", object="cube", style="pinch", seed=3, path="pick_cube_pinch_3.mcap")
    result.completion, result.assistance

- `config`: `SynthConfig` (rates and clocks, noise, retries, assistance bounds), `load_synth_config`;
- `runner`: `synthesize` (keep or retry), `run_attempt` (one simulated attempt), `SynthResult`;
- `scripts`: the scripted human (`Demonstrator` primitives, `Script`); `catalog`: the scripts by task; one module per task (`pick`, `rotate`,
  `wipe`, `drawer`); `grasping` fits a grasp style to an object; `motion` holds the pose arithmetic;
- `assist`: the weak virtual controller and its log; `streams`: the simulated devices;
- `behaviour`: the person's own ways of touching (side contacts, a resting finger, the palm rest); the glove's
  flaws are `human.flaws` (both: ``SynthConfig.touch``);
- `driver`: ``synthetic:TASK?...``, the demonstrator as a live sensor source (`SyntheticDriver`).
"""

from t2r_toolkit.synth.catalog import get_script, scripts
from t2r_toolkit.synth.config import SynthConfig, load_synth_config
from t2r_toolkit.synth.runner import SynthesisError, SynthResult, demo_filename, run_attempt, synthesize

__all__ = [
    "SynthConfig",
    "SynthResult",
    "SynthesisError",
    "demo_filename",
    "get_script",
    "load_synth_config",
    "run_attempt",
    "scripts",
    "synthesize",
]
