"""The package versions stored with every run are the ones importlib.metadata reports, read without
importing it (issue 18: its import costs about 25 ms of every ingest's start-up)."""

from __future__ import annotations

import importlib
import importlib.metadata
import sys
import zipfile
from pathlib import Path

import pytest

from workbench import __version__
from workbench.app import provenance
from workbench.app.provenance import package_versions


def _metadata_version(dist: str) -> str | None:
    importlib.invalidate_caches()
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def _quick_version(dist: str) -> str | None:
    return provenance._installed_version(dist, provenance._path_listings())


def _dist_info(root: Path, dirname: str, metadata: str | None) -> None:
    (root / dirname).mkdir(parents=True)
    if metadata is not None:
        (root / dirname / "METADATA").write_text(metadata, encoding="utf-8")


def test_the_versions_are_the_installed_distributions_versions() -> None:
    versions = package_versions()
    assert versions["workbench"] == __version__
    for dist in provenance._DISTRIBUTIONS:
        assert versions.get(dist) == _metadata_version(dist), dist


def test_the_installed_versions_are_read_without_asking_importlib_metadata() -> None:
    for dist in provenance._DISTRIBUTIONS:
        assert _quick_version(dist) == _metadata_version(dist), dist


@pytest.fixture
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A site directory ahead of the real ones on ``sys.path``."""
    root = tmp_path / "site"
    root.mkdir()
    monkeypatch.setattr(sys, "path", [str(root), *sys.path])
    return root


@pytest.mark.parametrize(("dirname", "metadata"), [
    ("Foo_Bar-2.0.dist-info", "Metadata-Version: 2.1\nName: Foo-Bar\nVersion: 2.0\n\nVersion: 9\n"),
    ("foo.bar-1.dist-info", "Metadata-Version: 2.1\nname: foo.bar\nVERSION:\t1.0rc1  \nSummary: x\n"),
    ("foo_bar-3.dist-info", "Metadata-Version: 2.1\nVersion: 3.0\r\nLicense: a\n    b\n"),
])
def test_a_dist_info_directory_gives_the_version_importlib_metadata_reads(site: Path, dirname: str,
                                                                          metadata: str) -> None:
    _dist_info(site, dirname, metadata)
    assert _quick_version("foo-bar") == _metadata_version("foo-bar") is not None


@pytest.mark.parametrize(("dirname", "metadata"), [
    ("foo_bar-1.egg-info", None),  # egg metadata: PKG-INFO
    ("foo_bar-1.dist-info", None),  # no METADATA file
    ("foo_bar-1.dist-info", "Metadata-Version: 2.1\nLicense: a\n  b\nVersion: 1.0\n"),  # a folded header
    ("foo_bar-1.dist-info", "Metadata-Version: 2.1\nVersion: 1.0\n  .post1\n"),  # a folded version
    ("foo_bar-1.dist-info", "Metadata-Version: 2.1\nName: foo_bar\n"),  # no version
])
def test_metadata_the_quick_reader_does_not_handle_is_left_to_importlib_metadata(
        site: Path, dirname: str, metadata: str | None) -> None:
    _dist_info(site, dirname, metadata)
    if dirname.endswith(".egg-info"):
        (site / dirname / "PKG-INFO").write_text("Metadata-Version: 1.1\nName: foo_bar\nVersion: 1.0\n")
    assert _quick_version("foo-bar") == provenance._UNSURE


def test_a_distribution_nowhere_on_the_path_is_not_installed(site: Path) -> None:
    _dist_info(site, "foo_barbaz-1.dist-info", "Version: 1\n")
    assert _quick_version("foo-bar") is None
    assert _metadata_version("foo-bar") is None


def test_a_zip_file_on_the_path_before_the_distribution_is_left_to_importlib_metadata(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    archive = tmp_path / "lib.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("foo_bar-4.dist-info/METADATA", "Metadata-Version: 2.1\nName: foo_bar\nVersion: 4\n")
    monkeypatch.setattr(sys, "path", [str(archive), *sys.path])
    assert _quick_version("foo-bar") == provenance._UNSURE
    assert provenance._metadata_version("foo-bar") == "4"


def test_another_distribution_finder_is_left_to_importlib_metadata(monkeypatch: pytest.MonkeyPatch) -> None:
    class Finder:
        @staticmethod
        def find_distributions(context: object = None) -> list[object]:
            return []

    monkeypatch.setattr(sys, "meta_path", [Finder(), *sys.meta_path])
    assert _quick_version("numpy") == provenance._UNSURE
