"""Shared fixtures: running the real `t2r` CLI, fake plugin distributions on a temporary path."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LEAP_TOML = REPO / "t2r_toolkit" / "hands" / "leap" / "leap_right.toml"


@dataclass
class CliResult:
    code: int
    out: str
    err: str


def installed_entry_point_plugins() -> list[str]:
    return sorted({ep.name for ep in entry_points(group="t2r")})


def run_t2r(*args: str, env: dict[str, str] | None = None, only_builtins: bool = False,
            timeout: float = 120) -> CliResult:
    """Run ``python -m t2r_toolkit.cli ARGS`` in a fresh process (plugins load from scratch)."""
    full_env = {**os.environ, **(env or {})}
    if only_builtins:
        disabled = [p for p in full_env.get("T2R_DISABLE_PLUGINS", "").split(",") if p]
        full_env["T2R_DISABLE_PLUGINS"] = ",".join(disabled + installed_entry_point_plugins())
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
    """A folder on sys.path (and PYTHONPATH for subprocesses) to drop fake plugin distributions into."""
    root = tmp_path / "site"
    root.mkdir()
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    return root
