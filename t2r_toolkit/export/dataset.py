"""A LeRobot v3.0 dataset folder, written with pyarrow: a new one, or episodes appended to one with the same features.

    root/meta/info.json                                 codebase_version, fps, features, totals, path templates
    root/meta/stats.json                                min max mean std count q01 q10 q50 q90 q99 per feature
    root/meta/tasks.parquet                             index: the task text, column task_index
    root/meta/episodes/chunk-000/file-000.parquet       one row per episode: length, tasks, where its frames and
                                                        videos are, its own stats/<feature>/<stat>
    root/data/chunk-000/file-000.parquet                one row per frame (vectors as fixed-size lists)
    root/videos/<key>/chunk-000/file-000.mp4            one file per episode and camera

Each writing session (one ``t2r export`` call) adds one data file and one episodes file, the next in their chunk,
as LeRobot does when it resumes a dataset; ``info.json`` is replaced last, so a session that stops half way leaves
the dataset it found (plus the episodes it finished, when it is closed).
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Self

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from t2r_toolkit.errors import T2RError
from t2r_toolkit.export.features import DEFAULT_FEATURES, FeatureMismatch, difference, video_keys
from t2r_toolkit.export.stats import STATS, Stats, from_json, pool_image_stats, to_json, vector_stats

log = logging.getLogger(__name__)

CODEBASE_VERSION = "v3.0"
CHUNKS_SIZE = 1000
"""Files per chunk folder (LeRobot's default)."""
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
INFO, STATS_FILE, TASKS = "meta/info.json", "meta/stats.json", "meta/tasks.parquet"


class DatasetError(T2RError):
    """A folder that is not a dataset this writer can create or extend."""


@dataclass(frozen=True)
class VideoFile:
    """Where one episode's frames of one camera are."""

    path: Path
    chunk_index: int
    file_index: int
    from_timestamp: float = 0.0
    to_timestamp: float = 0.0


def _next_index(root: Path, pattern: str) -> tuple[int, int]:
    """(chunk, file) after the last existing file of ``pattern`` (a glob under ``root``), (0, 0) for none."""
    found = sorted(root.glob(pattern))
    if not found:
        return 0, 0
    chunk = int(found[-1].parent.name.split("-")[1])
    file = int(found[-1].stem.split("-")[1]) + 1
    return (chunk + 1, 0) if file >= CHUNKS_SIZE else (chunk, file)


def _arrow_type(feature: dict) -> pa.DataType:
    scalar = pa.bool_() if feature["dtype"] == "bool" else pa.from_numpy_dtype(np.dtype(feature["dtype"]))
    return scalar if list(feature["shape"]) == [1] else pa.list_(scalar, int(np.prod(feature["shape"])))


def _write_tasks(path: Path, tasks: dict[str, int]) -> None:
    """``meta/tasks.parquet`` as pandas writes a frame indexed by the task text (what LeRobot reads back)."""
    names = sorted(tasks, key=tasks.get)
    pandas_meta = {"index_columns": ["__index_level_0__"], "column_indexes": [], "columns": [
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
         "metadata": None},
        {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object",
         "metadata": None}], "creator": {"library": "pyarrow", "version": pa.__version__}, "pandas_version": "2.2.0"}
    table = pa.table({"task_index": pa.array([tasks[n] for n in names], pa.int64()),
                      "__index_level_0__": pa.array(names, pa.string())})
    pq.write_table(table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()}), path)


def read_tasks(root: Path) -> dict[str, int]:
    """The task texts of a dataset and their indices."""
    path = Path(root) / TASKS
    if not path.exists():
        return {}
    table = pq.read_table(path)
    column = "__index_level_0__" if "__index_level_0__" in table.column_names else "task"
    return dict(zip(table[column].to_pylist(), table["task_index"].to_pylist()))


def _replace(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class DatasetWriter:
    """One writing session on a dataset folder (see the module docstring)::

        with DatasetWriter(root, features, fps=30, robot_type="leap_right", append=False) as out:
            video = out.video_file("observation.images.front")      # where to encode this episode's frames
            out.add(columns, task="...", videos={key: video}, image_stats={key: stats}, extra={...})
    """

    def __init__(self, root: str | Path, features: dict[str, dict], *, fps: int, robot_type: str,
                 append: bool = False):
        self.root = Path(root)
        self.fps, self.features = int(fps), {k: dict(v) for k, v in features.items()}
        info_path = self.root / INFO
        self.check_target(self.root, append=append)
        self._created = not self.root.exists()
        if info_path.exists():
            self.info = self._check_existing(info_path)
            self.features = self.info["features"]
        else:
            self.info = {"codebase_version": CODEBASE_VERSION, "robot_type": robot_type, "total_episodes": 0,
                         "total_frames": 0, "total_tasks": 0, "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": 100,
                         "video_files_size_in_mb": 200, "fps": self.fps, "splits": {},
                         "data_path": DATA_PATH, "video_path": VIDEO_PATH if video_keys(self.features) else None,
                         "features": self.features}
        self.tasks = read_tasks(self.root)
        self.data_chunk, self.data_file = _next_index(self.root, "data/chunk-*/file-*.parquet")
        self.meta_chunk, self.meta_file = _next_index(self.root, "meta/episodes/chunk-*/file-*.parquet")
        self._video_next = {key: _next_index(self.root, f"videos/{key}/chunk-*/file-*.mp4")
                            for key in video_keys(self.features)}
        self._schema = pa.schema([(k, _arrow_type(f)) for k, f in self.features.items() if f["dtype"] != "video"])
        self._data: pq.ParquetWriter | None = None
        self._episodes: list[dict] = []
        self._episode_stats: list[dict[str, Stats]] = []
        self.closed = False

    @property
    def data_path(self) -> Path:
        return self.root / DATA_PATH.format(chunk_index=self.data_chunk, file_index=self.data_file)

    @property
    def _partial(self) -> Path:
        """The data file while it is written (renamed at `close`: a killed session leaves no data file behind)."""
        return self.data_path.with_name(self.data_path.name + ".partial")

    @property
    def episodes(self) -> int:
        """Episodes in the dataset, this session's included."""
        return self.info["total_episodes"] + len(self._episodes)

    @property
    def frames(self) -> int:
        return self.info["total_frames"] + sum(e["length"] for e in self._episodes)

    @staticmethod
    def check_target(root: str | Path, *, append: bool) -> None:
        """`DatasetError` unless ``root`` is missing, empty, or a dataset and ``append``."""
        root = Path(root)
        if (root / INFO).exists():
            if not append:
                raise DatasetError(f"{root}: a dataset is already there; pass --append to add episodes to it, "
                                   "or choose another --out")
        elif root.exists() and (not root.is_dir() or any(root.iterdir())):
            raise DatasetError(f"{root}: not empty and not a LeRobot dataset (no {INFO}); choose another --out")

    def _check_existing(self, path: Path) -> dict:
        try:
            info = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{path}: not readable as JSON: {exc}") from None
        if info.get("codebase_version") != CODEBASE_VERSION:
            raise DatasetError(f"{path}: codebase_version {info.get('codebase_version')!r}; only {CODEBASE_VERSION} "
                               "datasets can be appended to")
        if info.get("fps") != self.fps:
            raise FeatureMismatch(f"{self.root}: the dataset is at {info.get('fps')} fps, this export at {self.fps} "
                                  f"(--fps {info.get('fps')})")
        self.check_features(self.features, info["features"], "these episodes", self.root)
        return info

    @staticmethod
    def check_features(features: dict[str, dict], dataset: dict[str, dict], source: str, root: Path) -> None:
        """`FeatureMismatch` when ``features`` (of the episode of ``source``) differ from the dataset's."""
        diff = difference(dataset, features)
        if diff is not None:
            raise FeatureMismatch(f"{source}: its episode's features differ from those of the dataset in {root}: "
                                  f"{diff}")

    def video_file(self, key: str) -> VideoFile:
        """The next free video file of ``key`` (an ``observation.images.*`` feature) for one episode."""
        chunk, file = self._video_next[key]
        return VideoFile(self.root / VIDEO_PATH.format(video_key=key, chunk_index=chunk, file_index=file), chunk, file)

    def add(self, columns: dict[str, np.ndarray], *, task: str, videos: dict[str, VideoFile] | None = None,
            image_stats: dict[str, Stats] | None = None, video_info: dict[str, dict] | None = None,
            extra: dict[str, str] | None = None) -> int:
        """Append one episode (``columns``: every non-video feature but the bookkeeping ones, (T, ...)); returns its
        episode index. ``videos``/``image_stats``/``video_info``: per video feature, its file (written), statistics
        and encoding; ``extra``: more columns of its episodes row (provenance)."""
        videos, image_stats, video_info = videos or {}, image_stats or {}, video_info or {}
        keys = [k for k, f in self.features.items() if f["dtype"] != "video" and k not in DEFAULT_FEATURES]
        missing = [k for k in keys if k not in columns] + [k for k in video_keys(self.features) if k not in videos]
        if missing:
            raise FeatureMismatch(f"episode lacks the dataset's features {', '.join(missing)}")
        T = len(columns["action"])
        index, start = self.episodes, self.frames
        if task not in self.tasks:
            self.tasks[task] = len(self.tasks)
        frame = np.arange(T)
        book = {"timestamp": (frame / self.fps).astype(np.float32), "frame_index": frame,
                "episode_index": np.full(T, index), "index": start + frame, "task_index": np.full(T, self.tasks[task])}
        arrays, stats = [], {}
        for key, f in self.features.items():
            if f["dtype"] == "video":
                continue
            values = np.asarray(book[key] if key in book else columns[key])
            if values.shape[1:] != tuple(s for s in f["shape"] if list(f["shape"]) != [1]):
                raise FeatureMismatch(f"episode column {key}: shape {values.shape[1:]}, expected {tuple(f['shape'])}")
            stats[key] = vector_stats(values.reshape(T, -1))
            typ = self._schema.field(key).type
            if pa.types.is_fixed_size_list(typ):
                flat = values.reshape(-1).astype(np.dtype(typ.value_type.to_pandas_dtype()))
                arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(flat, typ.value_type), typ.list_size))
            else:
                arrays.append(pa.array(values.astype(typ.to_pandas_dtype()), typ))
        for key, s in image_stats.items():
            stats[key] = s
        for key, info in video_info.items():
            self.features[key].setdefault("info", info)
        if self._data is None:
            self.data_path.parent.mkdir(parents=True, exist_ok=True)
            self._data = pq.ParquetWriter(self._partial, self._schema, compression="snappy")
        self._data.write_table(pa.Table.from_arrays(arrays, schema=self._schema))
        row = {"episode_index": index, "tasks": [task], "length": T, "data/chunk_index": self.data_chunk,
               "data/file_index": self.data_file, "dataset_from_index": start, "dataset_to_index": start + T}
        for key, video in videos.items():
            chunk, file = video.chunk_index, video.file_index
            row.update({f"videos/{key}/chunk_index": chunk, f"videos/{key}/file_index": file,
                        f"videos/{key}/from_timestamp": 0.0, f"videos/{key}/to_timestamp": T / self.fps})
            self._video_next[key] = (chunk + 1, 0) if file + 1 >= CHUNKS_SIZE else (chunk, file + 1)
        row.update({"meta/episodes/chunk_index": self.meta_chunk, "meta/episodes/file_index": self.meta_file})
        for key, s in stats.items():
            for name in STATS:
                row[f"stats/{key}/{name}"] = np.asarray(s[name]).tolist()
        row.update(extra or {})
        self._episodes.append(row)
        self._episode_stats.append(stats)
        return index

    def close(self) -> None:
        """Write this session's episodes file and the dataset's tasks, stats and (last) info; nothing when it added
        no episode."""
        if self.closed:
            return
        self.closed = True
        if self._data is not None:
            self._data.close()
            if self._episodes:
                os.replace(self._partial, self.data_path)
            else:
                self._partial.unlink(missing_ok=True)
        if not self._episodes:
            self._prune()
            return
        meta = self.root / EPISODES_PATH.format(chunk_index=self.meta_chunk, file_index=self.meta_file)
        meta.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(self._episodes, schema=self._episodes_schema()), meta)
        _write_tasks(self.root / TASKS, self.tasks)
        _replace(self.root / STATS_FILE, json.dumps(self._dataset_stats(), indent=2))
        info = dict(self.info)
        info.update(total_episodes=self.episodes, total_frames=self.frames, total_tasks=len(self.tasks),
                    splits={"train": f"0:{self.episodes}"}, features=self.features)
        self.info = info
        self._episodes = []
        _replace(self.root / INFO, json.dumps(info, indent=4))

    def _prune(self) -> None:
        """Remove the empty folders a session that added nothing leaves (the root too, when it made it)."""
        if not self.root.exists():
            return
        for folder in sorted((p for p in self.root.rglob("*") if p.is_dir()), key=lambda p: len(p.parts),
                             reverse=True):
            if not any(folder.iterdir()):
                folder.rmdir()
        if self._created and not any(self.root.iterdir()):
            self.root.rmdir()

    def _episodes_schema(self) -> pa.Schema:
        """Explicit types, so that every episodes file of the dataset has the same schema."""
        fields = []
        for key, value in self._episodes[0].items():
            if key == "tasks":
                typ = pa.list_(pa.string())
            elif key.startswith("stats/"):
                feature = key.split("/")[1]
                depth = 3 if self.features[feature]["dtype"] == "video" else 1
                typ = pa.int64() if key.endswith("/count") else pa.float64()
                for _ in range(depth if not key.endswith("/count") else 1):
                    typ = pa.list_(typ)
            elif isinstance(value, str):
                typ = pa.string()
            elif isinstance(value, float):
                typ = pa.float64()
            else:
                typ = pa.int64()
            fields.append((key, typ))
        return pa.schema(fields)

    def _dataset_stats(self) -> dict:
        """Exact vector statistics over every data file; image statistics pooled over every episode."""
        numeric = [k for k, f in self.features.items() if f["dtype"] != "video"]
        tables = [pq.read_table(p, columns=numeric) for p in sorted(self.root.glob("data/chunk-*/file-*.parquet"))]
        out = {}
        for key in numeric:
            column = pa.concat_arrays([c for t in tables for c in t[key].chunks])
            values = column.flatten().to_numpy(zero_copy_only=False) if pa.types.is_fixed_size_list(column.type) \
                else column.to_numpy(zero_copy_only=False)
            out[key] = to_json(vector_stats(np.asarray(values).reshape(len(column), -1)))
        for key in video_keys(self.features):
            out[key] = to_json(pool_image_stats(self._all_episode_stats(key)))
        return out

    def _all_episode_stats(self, key: str) -> list[Stats]:
        """``key``'s statistics of every episode, from the episodes files (this session's is written first)."""
        parts = []
        for path in sorted(self.root.glob("meta/episodes/chunk-*/file-*.parquet")):
            rows = pq.read_table(path, columns=[f"stats/{key}/{name}" for name in STATS]).to_pylist()
            parts += [from_json({name: row[f"stats/{key}/{name}"] for name in STATS}) for row in rows]
        return parts

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_info(root: str | Path) -> dict | None:
    """``meta/info.json`` of the dataset at ``root``, None where there is none."""
    path = Path(root) / INFO
    return json.loads(path.read_text()) if path.exists() else None


def episode_rows(root: str | Path) -> list[dict]:
    """Every row of the dataset's episodes files, in order."""
    rows = []
    for path in sorted(Path(root).glob("meta/episodes/chunk-*/file-*.parquet")):
        rows += pq.read_table(path).to_pylist()
    return rows
