"""Finding the bags in files and folders given on the command line."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from workbench.core.errors import BagError
from workbench.io.sniff import has_bag_magic, read_head

__all__ = ["BAG_SUFFIXES", "find_bags"]

BAG_SUFFIXES = frozenset({".bag", ".db3", ".mcap", ".zstd"})
"""Files with these suffixes are listed even when their bytes are not a bag's, so that a broken
file gets a diagnosis instead of being passed over."""

_SIDECARS = ("-wal", "-shm", "-journal")


def _is_candidate(path: Path) -> bool:
    if path.name.endswith(_SIDECARS):
        return False
    if path.suffix.lower() in BAG_SUFFIXES:
        return True
    try:
        return has_bag_magic(read_head(path, 16))
    except BagError:
        return False


def _walk(folder: Path) -> list[Path]:
    if (folder / "metadata.yaml").is_file():
        return [folder]
    out: list[Path] = []
    for root, dirs, files in os.walk(folder):
        base = Path(root)
        dirs.sort()
        keep = []
        for name in dirs:
            if (base / name / "metadata.yaml").is_file():
                out.append(base / name)
            else:
                keep.append(name)
        dirs[:] = keep
        out.extend(base / name for name in files if _is_candidate(base / name))
    return sorted(out, key=lambda p: p.parts)


def find_bags(paths: Sequence[Path]) -> list[Path]:
    """The bags in ``paths``, in a deterministic order.

    A file given explicitly is always listed (opening it tells what is wrong with it). Folders are
    searched recursively: a folder with ``metadata.yaml`` is one rosbag2 bag (its storage files are
    not listed separately); other files are listed when their bytes are a bag's or their suffix is
    one of :data:`BAG_SUFFIXES`. The bags found in one folder are sorted by path, component by
    component; arguments keep their order; a path found twice is listed once, where first found.

    Raises:
        BagError: a path does not exist.
    """
    found: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if path.is_dir():
            found.extend(_walk(path))
        elif path.exists():
            found.append(path)
        else:
            msg = f"{path}: no such file or directory"
            raise BagError(msg)
    return list(dict.fromkeys(found))
