"""Use-case configs: frozen dataclasses with defaults in one place, loaded from TOML sections.

A config file may hold several sections, one per use case::

    [ingest]
    topics = ["/camera/points", "/ft_sensor/wrench"]
    view_voxel_m = 0.05        # merge the viewing copy's points per 5 cm voxel (default 0: off)

    [ingest.time_sources]
    "/ft_sensor/wrench" = "log"
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from workbench.core import Interval, OneOf, check_param, config_to_dict, load_config, validate_dataclass

__all__ = ["DEFAULT_STORE", "FRAMES_PER_TASK_DEFAULT", "SPLIT_BYTES_DEFAULT", "IngestConfig",
           "load_ingest_config", "stored_config"]

DEFAULT_STORE = Path("workbench-store")
"""Store folder used when neither ``--store`` nor ``WORKBENCH_STORE`` is given."""

"""Model file used when ``--out`` / ``--model`` are not given (here, not in :mod:`workbench.app.model`,
so that the command line shows it without importing the analysis layer)."""

TimeSourceChoice = Literal["auto", "header", "log"]

_INGEST_CONSTRAINTS: dict[str, Interval | OneOf] = {
    "view_voxel_m": Interval(float, 0, None, closed="left"),
    "view_max_points": Interval(int, 1, None),
    "time_source": OneOf(("auto", "header", "log")),
    "batch_rows": Interval(int, 1, None),
    "max_force_n": Interval(float, 0, None, closed="neither"),
    "max_torque_nm": Interval(float, 0, None, closed="neither"),
    "max_position_m": Interval(float, 0, None, closed="neither"),
    "split_bytes": Interval(int, 0, None),
    "frames_per_task": Interval(int, 0, None),
}

SPLIT_BYTES_DEFAULT = 512 * 1024 * 1024
"""A bag larger than this is read by several tasks, one per chunk range of about this size."""

FRAMES_PER_TASK_DEFAULT = 256
"""A run with more frames than this has its features computed by several tasks, one per batch of
about this many frames, when tasks run side by side (``--jobs`` > 1 or ``--cluster``)."""


@dataclass(frozen=True)
class IngestConfig:
    """What ``workbench ingest`` reads and stores.

    ``topics`` empty means every PointCloud2 and WrenchStamped topic (plus ``/tf``, ``/tf_static``
    and PoseStamped topics, which later stages use). ``time_source`` ``auto`` takes the header stamp
    and falls back to the log time when the header stamp is zero; ``time_sources`` overrides it per
    topic. The viewing copy of each cloud is thinned to at most ``view_max_points`` points by an
    even stride; with ``view_voxel_m > 0`` points sharing a voxel of that size are then merged (their
    mean). The merge is off by default: it costs about 0.3 ms a frame, a sixth of an uncompressed
    bag's ingest time, and the thinned copy already serves the top and side views.
    ``batch_rows`` sets how much is buffered before it is written: wrench rows per batch (frames: a
    quarter of it; viewing-copy points: at most 100 times it, about 24 MB, and about a row group at a
    time once the run id is known). The first write opens the run
    and waits for the input's content hash, which is computed in a background thread meanwhile.

    Messages that cannot be decoded, and samples no sensor could have produced, are skipped and
    counted in the run's health (the run is then ``damaged``): a wrench with a non-finite component
    or a force (torque) vector longer than ``max_force_n`` (``max_torque_nm``), a tf transform or pose
    that is not finite, has a zero quaternion or lies farther than ``max_position_m`` from its parent
    frame's origin.

    ``split_bytes`` and ``frames_per_task`` spread the work of one large bag over tasks that run side
    by side (``--jobs`` > 1 or ``--cluster``): a bag larger than ``split_bytes`` is read by one task
    per chunk range of about that size, and when it is, the features of its frames are computed by
    one task per batch of about ``frames_per_task`` frames (0 turns either off). They change how the
    work is spread, never what is stored.
    """

    topics: tuple[str, ...] = ()
    time_source: TimeSourceChoice = "auto"
    time_sources: dict[str, TimeSourceChoice] = field(default_factory=dict)
    view_voxel_m: float = 0.0
    view_max_points: int = 2048
    batch_rows: int = 20_000
    max_force_n: float = 10_000.0
    max_torque_nm: float = 1_000.0
    max_position_m: float = 1e7
    split_bytes: int = SPLIT_BYTES_DEFAULT
    frames_per_task: int = FRAMES_PER_TASK_DEFAULT

    def __post_init__(self) -> None:
        validate_dataclass(self, _INGEST_CONSTRAINTS)
        for topic, source in self.time_sources.items():
            check_param(f"time_sources.{topic}", source, OneOf(("auto", "header", "log")))


def load_ingest_config(path: Path | None, overrides: dict[str, Any] | None = None) -> IngestConfig:
    """Load the ``[ingest]`` section of a TOML file (defaults when ``path`` is None)."""
    return load_config(IngestConfig, path, overrides, section="ingest")


def stored_config(config: IngestConfig) -> dict[str, Any]:
    """The config as stored with a run: every field that can change what is stored (not
    ``split_bytes`` and ``frames_per_task``, which only change how the work is spread over tasks)."""
    doc = config_to_dict(config)
    doc.pop("split_bytes", None)
    doc.pop("frames_per_task", None)
    return doc
