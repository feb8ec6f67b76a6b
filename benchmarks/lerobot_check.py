"""Does LeRobot itself load what ``t2r export lerobot`` writes, and train a Diffusion Policy on it?

    python benchmarks/lerobot_check.py WORKDIR [--out benchmarks/results/lerobot_check.json]

1. builds a virtual environment in ``WORKDIR/venv`` (once) with LeRobot 0.4.4, the last release for Python 3.11;
2. synthesizes two demonstrations and exports them with this tree's ``t2r export lerobot`` twice: with rendered
   frames (``WORKDIR/datasets/video``) and without (``--no-video``, ``WORKDIR/datasets/state``);
3. in the venv: ``LeRobotDatasetMetadata`` and ``LeRobotDataset`` open both; a Diffusion Policy config
   (``n_obs_steps=2``, ``horizon=16``) gives the ``delta_timestamps``; a ``DataLoader`` draws a batch of 8 (frames
   decoded by torchcodec from the AV1 videos); on the state dataset a ``DiffusionPolicy`` takes one training step
   (LeRobot's own normalizer from ``meta/stats.json``). Writes what passed, with the batch shapes, as JSON.

Why the venv is built the way it is (Python 3.11, the toolkit's CPU torch):

- LeRobot 0.6 needs Python >= 3.12; 0.4.4 pins torch < 2.11 and its extras, so it is installed ``--no-deps``
  beside the toolkit's torch (``--system-site-packages``) with the few packages loading a dataset needs;
- PyPI's torchvision wheels are CUDA builds whose operators do not load beside a CPU torch, and LeRobot imports
  torchvision at module level (transforms, the ResNet of the image encoder). The venv gets a stand-in
  ``torchvision`` package whose names import but raise when used: nothing below uses them (the state-only
  policy has no image encoder; videos are decoded by torchcodec), so a check that needed them would fail;
- torchcodec 0.13 loads beside torch 2.13 and uses the system's FFmpeg libraries (Debian: ``apt-get install -y
  libavcodec59 libavformat59 libavutil57 libswscale6 libswresample4 libavdevice59 libavfilter8``). Without them
  the video dataset's batch is reported as not decoded; the state dataset's checks still run.
"""

from __future__ import annotations

import argparse
import ctypes.util
import json
import os
import platform
import subprocess
import sys
import textwrap
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ["datasets>=4,<5", "pandas", "huggingface-hub>=0.34.2,<0.36", "draccus==0.10.0", "einops>=0.8,<0.9",
            "diffusers>=0.27.2,<0.36", "accelerate>=1.10,<2", "jsonlines", "termcolor", "deepdiff",
            "torchcodec==0.13.0"]
LEROBOT = "lerobot==0.4.4"
STAND_IN = {
    "__init__.py": '''
        """A stand-in for torchvision (see benchmarks/lerobot_check.py): its names import, and raise when used."""
        from torchvision import io, models, transforms

        __version__ = "0.0.0+stand-in"


        def set_video_backend(backend):
            raise NotImplementedError("stand-in torchvision: no video backend (decode with torchcodec)")
        ''',
    "io.py": '''
        class VideoReader:
            def __init__(self, *args, **kwargs):
                raise NotImplementedError("stand-in torchvision: no VideoReader (decode with torchcodec)")
        ''',
    "models.py": '"""No models: the stand-in has no ResNet (an image encoder fails here)."""\n',
    "transforms/__init__.py": '''
        from torchvision.transforms import v2


        class _Unavailable:
            def __init__(self, *args, **kwargs):
                raise NotImplementedError(f"stand-in torchvision: no {type(self).__name__}")


        class ToTensor(_Unavailable): ...
        class Resize(_Unavailable): ...
        class CenterCrop(_Unavailable): ...
        class RandomCrop(_Unavailable): ...
        ''',
    "transforms/v2/__init__.py": '''
        import torch

        from torchvision.transforms.v2 import functional


        class Transform(torch.nn.Module):
            """The base class LeRobot's own transforms derive from (never instantiated here)."""
        ''',
    "transforms/v2/functional.py": '"""Empty: nothing here is called."""\n',
    "transforms/functional.py": '"""Empty: nothing here is called."""\n',
}

CHECK = r'''
import json, sys, time
import torch
from lerobot.configs.types import FeatureType
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.datasets.utils import dataset_to_policy_features
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

root, train = sys.argv[1], sys.argv[2] == "train"
out = {"root": root}
meta = LeRobotDatasetMetadata("t2r/check", root=root)
out["episodes"], out["frames"], out["fps"] = meta.total_episodes, meta.total_frames, meta.fps
out["tasks"] = list(meta.tasks.index)
features = dataset_to_policy_features(meta.features)
outputs = {k: f for k, f in features.items() if f.type is FeatureType.ACTION}
inputs = {k: f for k, f in features.items() if k not in outputs}
out["policy_inputs"] = sorted(inputs)
cfg = DiffusionConfig(input_features=inputs, output_features=outputs, n_obs_steps=2, horizon=16, n_action_steps=8,
                      device="cpu")
delta = {k: [i / meta.fps for i in cfg.observation_delta_indices] for k in inputs}
delta["action"] = [i / meta.fps for i in cfg.action_delta_indices]
dataset = LeRobotDataset("t2r/check", root=root, delta_timestamps=delta, video_backend="torchcodec")
start = time.perf_counter()
batch = next(iter(torch.utils.data.DataLoader(dataset, batch_size=8, shuffle=True, num_workers=0)))
out["batch_s"] = time.perf_counter() - start
out["batch"] = {k: list(v.shape) for k, v in batch.items() if isinstance(v, torch.Tensor)}
out["batch_tasks"] = sorted(set(batch["task"]))
for key in cfg.image_features:
    images = batch[key]
    assert images.dtype == torch.float32 and 0.0 <= images.min() and images.max() <= 1.0, key
    out[f"{key}_mean"] = float(images.mean())
assert out["batch"]["action"][:2] == [8, 16] and out["batch"]["observation.state"][:2] == [8, 2]
if train:
    from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
    from lerobot.policies.diffusion.processor_diffusion import make_diffusion_pre_post_processors

    policy = DiffusionPolicy(cfg)
    pre, _ = make_diffusion_pre_post_processors(cfg, dataset_stats=meta.stats)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-4)
    loss, _ = policy.forward(pre(batch))
    loss.backward()
    optimizer.step()
    out["train_loss"] = float(loss)
    assert torch.isfinite(loss)
print(json.dumps(out))
'''


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, check=False, **kw)


def build_venv(venv: Path) -> list[str]:
    """Create the venv once; returns the steps taken."""
    python = venv / "bin" / "python"
    steps = []
    if not python.exists():
        run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)]).check_returncode()
        steps.append("venv")
    if run([str(python), "-c", "import lerobot"]).returncode != 0:
        for args in (["--no-deps", LEROBOT], PACKAGES):
            proc = run([str(python), "-m", "pip", "install", "-q", *args])
            if proc.returncode != 0:
                raise SystemExit(f"pip install {' '.join(args)} failed:\n{proc.stderr[-2000:]}")
        steps.append(f"pip install --no-deps {LEROBOT}; pip install {' '.join(PACKAGES)}")
    site = Path(run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip())
    for name, text in STAND_IN.items():
        path = site / "torchvision" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text).lstrip())
    steps.append("stand-in torchvision")
    return steps


def export(work: Path) -> dict[str, Path]:
    """Two synthetic demonstrations, exported with and without video by this tree's CLI."""
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    demos = work / "demos"
    if not list(demos.glob("*.mcap")):
        for task, seed in (("pick", 1), ("rotate", 2)):
            run([sys.executable, "-m", "t2r_toolkit", "demo", "synth", "--task", task, "--seed", str(seed), "--out",
                 str(demos)], env=env).check_returncode()
    files = sorted(map(str, demos.glob("*.mcap")))
    roots = {"video": work / "datasets" / "video", "state": work / "datasets" / "state"}
    for name, root in roots.items():
        if not (root / "meta" / "info.json").exists():
            extra = [] if name == "video" else ["--no-video"]
            proc = run([sys.executable, "-m", "t2r_toolkit", "export", "lerobot", *files, "--hand", "leap",
                        "--out", str(root), *extra], env=env)
            if proc.returncode != 0:
                raise SystemExit(f"t2r export lerobot failed: {proc.stderr[-2000:]}")
    return roots


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workdir", type=Path, help="folder for the venv, the demonstrations and the datasets")
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "lerobot_check.json")
    args = parser.parse_args()
    work = args.workdir.resolve()
    work.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    result = {"python": platform.python_version(), "lerobot": LEROBOT, "packages": PACKAGES,
              "ffmpeg_libraries": ctypes.util.find_library("avcodec") is not None,
              "venv": build_venv(work / "venv"), "checks": {}}
    python = str(work / "venv" / "bin" / "python")
    for name, root in export(work).items():
        proc = run([python, "-c", CHECK, str(root), "train" if name == "state" else "load"])
        ok = proc.returncode == 0
        result["checks"][name] = json.loads(proc.stdout.splitlines()[-1]) if ok else {
            "error": (proc.stderr.strip().splitlines() or ["?"])[-1]}
        result["checks"][name].update(passed=ok, root=f"datasets/{name}")  # no machine paths in the results
    result["seconds"] = time.perf_counter() - start
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: {"passed": v["passed"], **({"error": v["error"]} if "error" in v else {})}
                      for k, v in result["checks"].items()}, indent=2))
    sys.exit(0 if all(v["passed"] for v in result["checks"].values()) else 1)


if __name__ == "__main__":
    main()
