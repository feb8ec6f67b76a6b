"""Listing commands imports nothing heavy: a command imports MuJoCo, mink, torch, viser, trimesh and the stage
modules when it runs, and registering the plugins imports none of them (issue 12). Each check is a fresh
interpreter, since this test process has long imported everything."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import REPO

HEAVY = ("mujoco", "mink", "torch", "viser", "trimesh", "scipy", "matplotlib", "ray", "t2r_toolkit.reference",
         "t2r_toolkit.sim", "t2r_toolkit.tasks.base", "t2r_toolkit.collect.loop")

PROBE = """
import contextlib, io, json, sys
from t2r_toolkit.cli import main
with contextlib.redirect_stdout(io.StringIO()) as out:
    code = main(sys.argv[1:])
print(json.dumps({"code": code, "out": out.getvalue(), "modules": sorted(sys.modules)}))
"""


def modules_after(*args: str) -> tuple[int, str, set[str]]:
    proc = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True, cwd=REPO,
                          timeout=60, check=True)
    result = json.loads(proc.stdout.splitlines()[-1])
    return result["code"], result["out"], set(result["modules"])


@pytest.mark.parametrize("args", [["--help"], ["hands", "list"], ["hands", "list", "--json"], ["--version"]])
def test_listing_imports_no_heavy_module(args):
    code, out, modules = modules_after(*args)
    assert code == 0 and out
    assert not {m for m in modules if m in HEAVY or m.split(".")[0] in HEAVY}


def test_running_a_command_imports_what_it_needs():
    """The property above is not vacuous: `hands show` compiles the hand in MuJoCo."""
    code, out, modules = modules_after("hands", "show", "leap")
    assert code == 0 and "leap_right (right hand, 16 DoF)" in out
    assert "mujoco" in modules
