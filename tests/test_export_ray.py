"""``t2r export lerobot DEMOS... --ray``: every demonstration's episode made by a task on a local Ray instance with
2 CPUs, the dataset written by the driver in the order given: the same parquet tables, metadata and decoded video
frames as the in-process export; an error keeps the episodes before it, as in process; and nothing imports Ray
without --ray."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import REPO, t2r

pytest.importorskip("ray", reason="the ray extra is not installed (pip install 't2r-toolkit[ray]')")

FRONT = "observation.images.front"


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> list[Path]:
    from teacher.teacher_helpers import write_human_demo

    root = tmp_path_factory.mktemp("export_ray")
    paths = [root / f"pick_cube_{seed}.mcap" for seed in (2, 1)]  # not in name order: the order given is kept
    for seed, path in zip((2, 1), paths):
        write_human_demo(path, seconds=0.4, seed=seed)
    return paths


def _tables(root: Path) -> dict[str, object]:
    """Every parquet file of the dataset, by its path in it."""
    return {str(p.relative_to(root)): pq.read_table(p) for p in sorted(root.rglob("*.parquet"))}


def _frames(path: Path) -> np.ndarray:
    import av

    with av.open(str(path)) as video:
        return np.stack([f.to_ndarray(format="rgb24") for f in video.decode(video=0)])


def test_export_on_ray_writes_the_in_process_dataset(demos, local_ray, tmp_path):
    pytest.importorskip("av", reason="video export needs PyAV: pip install 't2r-toolkit[export]'")
    args = ["export", "lerobot", *map(str, demos), "--hand", "leap", "--width", "64"]
    here, there = tmp_path / "here", tmp_path / "ray"
    r = t2r(*args, "--out", str(here))
    assert r.code == 0, r.err
    r = t2r(*args, "--out", str(there), "--ray", "auto")
    assert r.code == 0, r.err
    assert r.out.startswith(f"{there}: 2 episodes, ")
    assert sum(": 11 frames" in line for line in r.err.splitlines()) == 2, r.err
    a, b = _tables(here), _tables(there)
    assert list(a) == list(b) == ["data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet",
                                  "meta/tasks.parquet"]
    for name in a:
        assert a[name].equals(b[name]), name
    assert b["meta/episodes/chunk-000/file-000.parquet"]["t2r/source"].to_pylist() == [p.name for p in demos]
    for name in ("meta/info.json", "meta/stats.json"):
        assert json.loads((here / name).read_text()) == json.loads((there / name).read_text()), name
    videos = sorted(p.relative_to(here) for p in here.rglob("*.mp4"))
    assert videos == sorted(p.relative_to(there) for p in there.rglob("*.mp4"))
    assert len(videos) == 2
    for video in videos:
        assert np.array_equal(_frames(here / video), _frames(there / video)), video


def test_an_error_on_ray_keeps_the_episodes_before_it(demos, local_ray, tmp_path):
    bad = demos[0].with_name("not_mcap.mcap")
    bad.write_text("not an MCAP file")
    out = tmp_path / "partial"
    r = t2r("export", "lerobot", str(demos[1]), str(bad), str(demos[0]), "--hand", "leap", "--no-video",
            "--out", str(out), "--ray", "auto")
    assert r.code == 2 and r.err.strip().splitlines()[-1] == (
        f"error: {bad}: not an MCAP file (bad magic bytes) (the 1 episode exported before it is kept in {out})"), r.err
    rows = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [row["t2r/source"] for row in rows] == [demos[1].name]


def test_without_ray_export_imports_nothing_of_it():
    probe = ("import sys; import t2r_toolkit.cli.export, t2r_toolkit.export.lerobot; from t2r_toolkit.cli import main;"
             "main(['export', 'lerobot', '--help']); print('ray' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=REPO, check=True).stdout
    assert out.strip().splitlines()[-1] == "False"
