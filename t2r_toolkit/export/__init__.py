"""Robot-ready data: demonstrations as datasets of robot episodes (``docs/export.md``).

- `lerobot`: `export_lerobot`, `ExportOptions` (``t2r export lerobot``);
- `episode`: `robot_episode` (retarget, simulate, render one demonstration), `episode_cameras`;
- `dataset`: `DatasetWriter`, the LeRobot v3.0 layout with pyarrow; `features`: the feature table; `stats`;
- `render`: `FrameRenderer` (headless MuJoCo rendering, EGL or OSMesa); `video`: `VideoWriter` (PyAV, AV1).
"""

from t2r_toolkit.export.episode import ExportError, RobotEpisode, episode_cameras, robot_episode
from t2r_toolkit.export.lerobot import ExportOptions, ExportSummary, export_lerobot

__all__ = ["ExportError", "ExportOptions", "ExportSummary", "RobotEpisode", "episode_cameras", "export_lerobot",
           "robot_episode"]
