"""Provenance: content hashes of inputs and the versions written with every run and model."""

from __future__ import annotations

import functools
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import blake3

from workbench import __version__

__all__ = ["InputFiles", "input_files", "package_versions"]

_CHUNK = 8 << 20


@dataclass(frozen=True, slots=True)
class InputFiles:
    """The files that make up one bag input."""

    path: Path
    files: tuple[Path, ...]

    @property
    def size_bytes(self) -> int:
        return sum(f.stat().st_size for f in self.files)

    def content_hash(self) -> str:
        """BLAKE3 over the files' relative names and contents: the run id (24 hex digits).

        BLAKE3 (cryptographic, about 5 GB/s on one core here against 1.2 GB/s for SHA-256) keeps
        hashing a small part of ingest even for multi-GB bags."""
        h = blake3.blake3()
        is_dir = self.path.is_dir()
        for f in self.files:
            if is_dir:
                h.update(str(f.relative_to(self.path)).encode() + b"\0")
            with f.open("rb", buffering=0) as fh:
                while chunk := fh.read(_CHUNK):
                    h.update(chunk)
        return h.hexdigest()[:24]


def input_files(path: Path) -> InputFiles:
    """All regular files of a bag input (a file, or a rosbag2 directory), in a stable order."""
    if path.is_dir():
        files = sorted(
            (Path(root) / name for root, _dirs, names in os.walk(path) for name in names),
            key=lambda p: str(p.relative_to(path)),
        )
        return InputFiles(path, tuple(f for f in files if f.is_file()))
    return InputFiles(path, (path,))


def package_versions() -> dict[str, str]:
    """Versions of the workbench and the libraries whose behaviour shapes its results (read from the
    package metadata once per process: it takes a few milliseconds, once per stored run otherwise)."""
    return dict(_package_versions())


_DISTRIBUTIONS: Final = ("rosbags", "mcap", "numpy", "pyarrow", "duckdb", "open3d", "scikit-learn", "mujoco")
_UNSURE: Final = "?"  # the quick reader cannot tell: ask importlib.metadata
_HEADER: Final = re.compile(r"[\041-\071\073-\176]+:")  # the email feed parser's header name


@functools.cache
def _package_versions() -> tuple[tuple[str, str], ...]:
    out = {"workbench": __version__}
    listings = _path_listings()
    for dist in _DISTRIBUTIONS:
        version = _installed_version(dist, listings)
        if version == _UNSURE:
            version = _metadata_version(dist)
        if version is not None:
            out[dist] = version
    return tuple(out.items())


def _metadata_version(dist: str) -> str | None:
    """``importlib.metadata.version`` (None: not installed); its import costs about 25 ms (email,
    zipfile, csv), so it is asked only when :func:`_installed_version` cannot tell."""
    import importlib.metadata

    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


_Listing = tuple[Path, dict[str, str] | None]
"""One ``sys.path`` entry and its metadata directories by normalised distribution name, the first of
each name in listing order (None: a zip file, an egg, something else to leave alone)."""


def _path_listings() -> list[_Listing] | None:
    """The entries of ``sys.path`` with their metadata directories, in order (None: another finder on
    ``sys.meta_path`` also finds distributions)."""
    from importlib.machinery import PathFinder

    if any(hasattr(f, "find_distributions") for f in sys.meta_path if f is not PathFinder):
        return None
    out: list[_Listing] = []
    for entry in sys.path:
        if not isinstance(entry, str) or entry.lower().endswith(".egg"):
            out.append((Path(), None))
            continue
        root = Path(entry)
        try:
            children = os.listdir(root)  # noqa: PTH208 (its order decides a tie, as in importlib)
        except OSError:
            if root.exists():
                out.append((root, None))  # a zip file
            continue
        found: dict[str, str] = {}
        for child in children:
            low = child.lower()
            if low.endswith((".dist-info", ".egg-info")):
                found.setdefault(_normalized(low.rpartition(".")[0].partition("-")[0]), child)
        out.append((root, found))
    return out


def _installed_version(dist: str, listings: list[_Listing] | None) -> str | None:
    """The version ``importlib.metadata.version(dist)`` returns, read without importing it (None: not
    installed), or ``_UNSURE`` for a layout this reader does not handle.

    The same search: the first ``*.dist-info`` directory along ``sys.path`` whose name part, normalised
    as in ``importlib.metadata.Prepared``, is ``dist``'s; its ``METADATA`` file's first ``Version``
    header. Zip files and eggs on the path, ``*.egg-info`` metadata, other distribution finders on
    ``sys.meta_path`` and headers continued on the next line are left to importlib.metadata."""
    if listings is None:
        return _UNSURE
    wanted = _normalized(dist)
    for root, found in listings:
        if found is None:
            return _UNSURE
        child = found.get(wanted)
        if child is not None:
            if child.lower().endswith(".egg-info"):
                return _UNSURE
            return _version_header(root / child / "METADATA")
    return None


def _normalized(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower().replace("-", "_")


def _version_header(path: Path) -> str:
    """The first ``Version`` header of a core metadata file, as the email parser reads it."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return _UNSURE
    lines = text.split("\n")
    for i, line in enumerate(lines):
        if not line:
            break  # end of the headers
        if _HEADER.match(line) is None:
            return _UNSURE  # a continued header, or no header the email parser would read
        name, _, value = line.partition(":")
        if name.lower() == "version":
            follows = lines[i + 1] if i + 1 < len(lines) else ""
            return _UNSURE if follows[:1] in (" ", "\t") else value.lstrip(" \t")
    return _UNSURE
