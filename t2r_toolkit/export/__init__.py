"""Robot-ready data: demonstrations as datasets of robot episodes (``docs/export.md``).

- `lerobot`: `export_lerobot`, `ExportOptions` (``t2r export lerobot``); `foxglove`: `export_foxglove`
  (``t2r export foxglove``, a companion MCAP in Foxglove's schemas), `scene` its robot geoms;
- `episode`: `robot_episode` (retarget, simulate, render one demonstration), `episode_cameras`; `produce`: one
  demonstration's episode with its videos encoded (`make_episode`), in process or in a Ray task (`parallel`,
  ``--ray``);
- `dataset`: `DatasetWriter`, the LeRobot v3.0 layout with pyarrow; `features`: the feature table; `stats`;
- `render`: `FrameRenderer` (headless MuJoCo rendering, EGL or OSMesa); `video`: `VideoWriter` (PyAV, AV1);
- `processing`: the frame-processor interface (`FrameProcessor`, `CameraFrame`); `classical` the built-in one,
  registered by `builtin` (``t2r_frame_processors``).

The names below import their modules on first use, so the plugin registration (`builtin`) imports nothing heavy.
"""

from t2r_toolkit.lazy import lazy_exports

__all__ = ["ExportError", "ExportOptions", "ExportSummary", "RobotEpisode", "episode_cameras", "export_lerobot",
           "robot_episode"]

__getattr__, __dir__ = lazy_exports(__name__, {
    "episode": ("ExportError", "RobotEpisode", "episode_cameras", "robot_episode"),
    "lerobot": ("ExportOptions", "ExportSummary", "export_lerobot"),
})
