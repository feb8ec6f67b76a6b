"""Shared fixtures: running the real `t2r` CLI (in this process, or in a fresh one where a test needs a process of
its own), fake plugin distributions on a temporary path."""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LEAP_TOML = REPO / "t2r_toolkit" / "hands" / "leap" / "leap_right.toml"
ALLEGRO_PLUGIN = REPO / "plugins" / "t2r-allegro"
ALLEGRO_SESSION_ENV = "T2R_TEST_ALLEGRO_TARGET"
"""Set to the folder the Allegro plugin was installed into for this test session, when it was not installed."""


def _installed(dist: str) -> bool:
    from importlib.metadata import PackageNotFoundError, distribution

    try:
        distribution(dist)
    except PackageNotFoundError:
        return False
    return True


def pytest_configure(config):
    """The tests that run two hands side by side use the Allegro plugin (plugins/t2r-allegro), which the README
    installs only after the first test run. When it is not installed, install it for this session with pip into a
    folder of its own (on sys.path and PYTHONPATH, removed afterwards): it is found through its entry point exactly
    as after ``pip install ./plugins/t2r-allegro``, and this environment is left untouched."""
    if _installed("t2r-allegro") or ALLEGRO_SESSION_ENV in os.environ:
        return
    root = Path(tempfile.mkdtemp(prefix="t2r-allegro-"))
    source, target = root / "src", root / "site"
    shutil.copytree(ALLEGRO_PLUGIN, source)  # pip builds in the copy: no build files in the repository
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-deps",
                    "--no-build-isolation", "--no-index", "--target", str(target), str(source)],
                   check=True, capture_output=True)
    sys.path.insert(0, str(target))
    os.environ["PYTHONPATH"] = os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    os.environ[ALLEGRO_SESSION_ENV] = str(target)
    config.add_cleanup(lambda: shutil.rmtree(root, ignore_errors=True))


def pytest_report_header(config):
    if ALLEGRO_SESSION_ENV in os.environ:
        return f"t2r-allegro: not installed here; installed for this session into {os.environ[ALLEGRO_SESSION_ENV]}"
    return None


@dataclass
class CliResult:
    code: int
    out: str
    err: str


def installed_entry_point_plugins() -> list[str]:
    return sorted({ep.name for ep in entry_points(group="t2r")})


def _with_only_builtins(env: dict[str, str]) -> dict[str, str]:
    disabled = [p for p in env.get("T2R_DISABLE_PLUGINS", os.environ.get("T2R_DISABLE_PLUGINS", "")).split(",") if p]
    return {**env, "T2R_DISABLE_PLUGINS": ",".join(disabled + installed_entry_point_plugins())}


def t2r(*args: str, env: dict[str, str] | None = None, only_builtins: bool = False) -> CliResult:
    """Run ``t2r ARGS`` in this process (`t2r_toolkit.cli.main`, its stdout and stderr captured): the command line
    exactly as the console script runs it, plugins loaded from scratch, ``env`` set while it runs."""
    from t2r_toolkit import plugins
    from t2r_toolkit.cli import main

    overrides = _with_only_builtins(dict(env or {})) if only_builtins else dict(env or {})
    saved = {key: os.environ.get(key) for key in overrides}
    os.environ.update(overrides)
    importlib.invalidate_caches()  # plugin distributions a test just wrote
    plugins.reset()
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(args))
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        plugins.reset()
    return CliResult(code, out.getvalue(), err.getvalue())


def run_t2r(*args: str, env: dict[str, str] | None = None, only_builtins: bool = False,
            timeout: float = 120) -> CliResult:
    """Run ``python -m t2r_toolkit.cli ARGS`` in a fresh process, for what needs one (signals, a fresh
    interpreter's imports, an environment changed by pip); otherwise use `t2r`."""
    full_env = {**os.environ, **(env or {})}
    if only_builtins:
        full_env = _with_only_builtins(full_env)
    proc = subprocess.run([sys.executable, "-m", "t2r_toolkit.cli", *args], capture_output=True, text=True,
                          env=full_env, timeout=timeout)
    return CliResult(proc.returncode, proc.stdout, proc.stderr)


def make_plugin_dist(root: Path, dist: str, ep_name: str, module: str, code: str) -> Path:
    """A minimal installed distribution (dist-info with an entry point in group t2r) under ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    info = root / f"{dist.replace('-', '_')}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[t2r]\n{ep_name} = {module}\n")
    (root / f"{module}.py").write_text(textwrap.dedent(code))
    return root


@pytest.fixture
def plugin_path(tmp_path, monkeypatch):
    """A folder on sys.path (and PYTHONPATH for subprocesses) to drop fake plugin distributions into; their modules
    are forgotten afterwards, so that the next test's plugin of the same module name is imported afresh."""
    from t2r_toolkit import plugins

    root = tmp_path / "site"
    root.mkdir()
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    yield root
    for name, module in list(sys.modules.items()):
        if str(getattr(module, "__file__", None) or "").startswith(str(root)):
            del sys.modules[name]
    plugins.reset()


@pytest.fixture(scope="session")
def local_ray():
    """A local Ray instance with 2 CPUs for the ``--ray`` tests (skipped without the ray extra), one per session:
    starting one takes 10-20 s."""
    ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install 't2r-toolkit[ray]')")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)  # not a cluster running here
    yield ray
    ray.shutdown()


@pytest.fixture(scope="session")
def camera_demo(tmp_path_factory) -> Path:
    """A synthetic pick demonstration filmed by its camera (``t2r demo synth --camera``), shared by the camera and
    frame-processor tests (rendering it takes seconds)."""
    from t2r_toolkit.synth import SynthConfig, synthesize

    path = tmp_path_factory.mktemp("camera_demo") / "pick_cube_pinch_1.mcap"
    synthesize("pick", object="cube", seed=1, speed="fast", path=path,
               config=SynthConfig.model_validate({"camera": {"enabled": True}}))
    return path


def skin_mask(rgb):
    """(H, W) bool: the simulated person's skin (rgba 0.85 0.68 0.58, shaded) in a synthetic camera frame, not the
    flat-lit table (the commonest colour of the lit pixels), the red cube or the edges they blend into."""
    import cv2
    import numpy as np

    rgb = rgb.astype(int)
    lit = rgb.reshape(-1, 3)[rgb.reshape(-1, 3).max(axis=1) > 40]  # not the black sky
    colours, counts = np.unique(lit // 8, axis=0, return_counts=True)
    table = 8 * colours[np.argmax(counts)] + 4
    skin = ((rgb[..., 0] > rgb[..., 1]) & (rgb[..., 1] > rgb[..., 2]) & (rgb[..., 0] - rgb[..., 2] > 25)
            & (rgb[..., 1] > 0.68 * rgb[..., 0]) & (np.abs(rgb - table).max(axis=-1) > 15))  # skin g/r ~0.8, cube ~0.4
    edges = ((rgb[..., 0] - rgb[..., 1] > 60) | (rgb.max(axis=-1) < 40)).astype(np.uint8)  # the cube, the sky
    return skin & (cv2.dilate(edges, np.ones((7, 7), np.uint8)) == 0)  # their blended edges are not skin
