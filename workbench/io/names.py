"""Message type names as the workbench spells them: ``pkg/msg/Type`` for ROS 1 and ROS 2 alike."""

from __future__ import annotations

__all__ = ["normalize_msgtype"]


def normalize_msgtype(name: str) -> str:
    """Return ``name`` as ``pkg/msg/Type``.

    ROS 1 and early rosbag2 write ``pkg/Type``; ROS 2 writes ``pkg/msg/Type`` (or ``pkg/srv/Type_Event``).
    Names that already have an interface kind, and names that are not ``pkg/Type`` at all, are returned
    unchanged (stripped of surrounding whitespace and slashes).
    """
    cleaned = name.strip().strip("/")
    parts = cleaned.split("/")
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    return cleaned
