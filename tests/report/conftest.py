"""Fixtures of the report tests: the known store of ``knownstore.py`` (on the import path)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from knownstore import make_known_store


@pytest.fixture(scope="session")
def known_report(tmp_path_factory: pytest.TempPathFactory):
    """The report (HTML and PDF) of the known store with a model fitted on it: a ``ReportResult``."""
    from workbench.app.model import fit_model
    from workbench.app.report import make_report

    tmp = tmp_path_factory.mktemp("known-report")
    root = make_known_store(tmp / "known")
    fit_model(root, out=tmp / "model.pkl")
    return make_report(root, tmp / "out", model_path=tmp / "model.pkl", fmt="both")


@pytest.fixture
def known_store(tmp_path: Path) -> Path:
    """The store of :data:`knownstore.KNOWN`, labelled."""
    return make_known_store(tmp_path / "known")
