"""The Foxglove layout shipped with the workbench (``foxglove_layout.json``): a 3D panel following
the robot frame with the cloud and the obstacles, a plot of fx, fy, fz and |f|, and the push events'
log. Import it in Foxglove with Layouts -> Import from file."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any, Final

__all__ = ["LAYOUT_FILE", "layout_document", "write_layout"]

LAYOUT_FILE: Final = "foxglove_layout.json"
"""The layout's file name, in the package and beside the exports."""


def layout_document(robot_frame: str = "base_link") -> dict[str, Any]:
    """The shipped layout, its 3D panel and grid in ``robot_frame``."""
    doc: dict[str, Any] = json.loads(resources.files("workbench.viewer").joinpath(LAYOUT_FILE)
                                     .read_text(encoding="utf-8"))
    for key, panel in doc["configById"].items():
        if key.startswith("3D!"):
            panel["followTf"] = robot_frame
            for layer in panel.get("layers", {}).values():
                if "frameId" in layer:
                    layer["frameId"] = robot_frame
    return doc


def write_layout(out_dir: Path, robot_frame: str = "base_link") -> Path:
    """Write the layout (in ``robot_frame``) to ``out_dir/foxglove_layout.json`` and return its path."""
    path = out_dir / LAYOUT_FILE
    path.write_text(json.dumps(layout_document(robot_frame), indent=2) + "\n", encoding="utf-8")
    return path
