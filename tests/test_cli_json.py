"""``--json`` prints only JSON on stdout (a library's banner goes to stderr), and no JSON the toolkit writes holds a
bare NaN (null instead: `t2r_toolkit.jsonio`)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import t2r
from test_collect import scripted_pick

from t2r_toolkit.jsonio import dumps, plain, write_json


def strict_loads(text: str):
    """`json.loads` that refuses NaN/Infinity, as a standard JSON parser (JavaScript's, jq) does."""
    def refuse(constant: str):
        raise ValueError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def test_nan_and_inf_become_null_and_numpy_values_plain(tmp_path):
    value = {"f1": math.nan, "inf": -math.inf, 3: np.float32(0.5), "q": np.array([1.0, np.nan]), "n": np.int64(4),
             "ok": np.bool_(True), "t": (1, 2)}
    assert plain(value) == {"f1": None, "inf": None, "3": 0.5, "q": [1.0, None], "n": 4, "ok": True, "t": [1, 2]}
    assert strict_loads(dumps(value)) == plain(value)
    assert strict_loads(write_json(tmp_path / "x.json", value).read_text()) == plain(value)
    with pytest.raises(TypeError, match="object is not JSON"):
        dumps({"x": object()})


@pytest.fixture(scope="module")
def short_pick(tmp_path_factory):
    """1 s of a scripted pick: the hand has not reached the cube, so precision, recall, F1 and onset are undefined."""
    return scripted_pick(tmp_path_factory.mktemp("src") / "short.mcap", seconds=1.0)


def test_eval_writes_null_for_undefined_metrics_in_metrics_json_and_json_output(short_pick, tmp_path):
    result = t2r("eval", str(short_pick), "--json", "--out", str(tmp_path))
    assert result.code == 0, result.err
    rows = strict_loads(result.out)  # stdout is exactly the JSON
    assert rows[0]["preference"]["f1_pct"] is None and rows[0]["preference"]["onset_ms"] is None
    metrics = strict_loads((tmp_path / "metrics.json").read_text())
    assert metrics["rows"] == rows and "NaN" not in (tmp_path / "metrics.json").read_text()
    assert "[1/1] short.mcap: 30/30 frames (100%)" in result.err  # progress on stderr


def test_collect_json_with_the_viewer_prints_only_json(tmp_path_factory, tmp_path):
    """viser's banner ("viser ... HTTP ... Websocket") went to stdout, ahead of the JSON."""
    pick = scripted_pick(tmp_path_factory.mktemp("src") / "pick.mcap", seconds=1.5)
    result = t2r("collect", "--port", "0", "--source", f"replay:{pick}", "--episodes", "1", "--out", str(tmp_path),
                 "--json")
    assert result.code == 0, result.err
    (summary,) = strict_loads(result.out)
    assert summary["kept"] and summary["path"] == str(tmp_path / "episode_001.mcap")
    assert "Websocket" in result.err and "viewer: http://127.0.0.1:" in result.err  # the banner, on stderr


def test_stdout_to_stderr_moves_c_level_writes_too_in_a_real_process():
    """A C library writes to file descriptor 1 directly: only a real process shows that it is moved."""
    import subprocess
    import sys

    from conftest import REPO

    code = ("import os; from t2r_toolkit.cli.output import stdout_to_stderr\n"
            "with stdout_to_stderr() as out:\n"
            "    os.write(1, b'from C\\n'); print('from Python'); out.write('the result\\n')\n"
            "print('after')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "the result\nafter\n"
    assert "from C\n" in proc.stderr and "from Python\n" in proc.stderr
