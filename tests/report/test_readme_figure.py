"""The README's figure is the 90-run seed-0 demo's, drawn by today's code (issue 15).

A full demo takes minutes, so the chain is checked link by link, each cheaply:

1. ``make demo`` copies the demo report's force figure and the two CSVs it is drawn from to
   ``docs/`` (the Makefile's recipe names the files the report writes), and the README embeds it;
2. the committed PNG is what the report's figure code draws today from the committed summary CSV
   (drawn again here and compared pixel block by pixel block): a change of the figure code or of the
   numbers without ``make demo`` fails here;
3. the committed summary is the force section's summary of the committed per-run CSV;
4. the per-run CSV holds the 90 runs of the seed-0 campaign (their bag names follow from the
   campaign plan), and one of them (run 14, downhill rock2, the group the issue found stale) is
   simulated and ingested again here: its run id (the bag's content hash), f_max and outcome are the
   CSV's. The other 89 runs are not re-derived (that is the minutes-long demo).
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from workbench.report import DataTable, Section, force_section, section_figures
from workbench.report.render import write_png

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / "docs"
PNG = DOCS / "demo-force-by-terrain-rock.png"
SUMMARY = DOCS / "demo-force-by-terrain-rock.csv"
RUNS = DOCS / "demo-force-runs.csv"
DEMO_RUNS, DEMO_SEED, CHECKED_RUN = 90, 0, 14
HINT = "run `make demo` to draw the README's figure again and commit docs/"


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


TEXT_COLUMNS = {"run_id", "name", "terrain", "rock", "outcome"}


def cell(column: str, v: str) -> str | int | float | bool | None:
    """A CSV cell back as the report wrote it (see ``DataTable.to_csv``)."""
    if v == "":
        return None
    if column in TEXT_COLUMNS:
        return v
    if v in ("True", "False"):
        return v == "True"
    for kind in (int, float):
        try:
            return kind(v)
        except ValueError:
            pass
    return v


def table(name: str, path: Path) -> DataTable:
    rows = read_csv(path)
    return DataTable(name, tuple(rows[0]), tuple(tuple(cell(c, v) for c, v in r.items()) for r in rows))


def delta_n() -> float:
    from workbench.analysis import FitConfig

    return float(FitConfig().delta_n)  # the demo's model is fitted with the default config


def test_make_demo_copies_the_reports_force_figure_and_its_numbers_which_the_readme_embeds():
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert f"]({PNG.relative_to(REPO)})" in readme
    recipe = (REPO / "Makefile").read_text(encoding="utf-8").split("\ndemo:", 1)[1].split("\n\n", 1)[0]
    copies = dict(re.findall(r"cp \$\(DEMO\)/(\S+) (\S+)", recipe))
    # the names the report gives the figure and its tables
    from workbench.report.render import _csv_name

    section = Section("force", "", (table("force_by_terrain_rock", SUMMARY), table("run_f_max", RUNS)),
                      facts={"delta_n": delta_n()})
    [figure] = section_figures(section)
    assert copies == {
        f"figures/{figure.name}.png": str(PNG.relative_to(REPO)),
        f"data/{_csv_name(section, section.tables[0])}": str(SUMMARY.relative_to(REPO)),
        f"data/{_csv_name(section, section.tables[1])}": str(RUNS.relative_to(REPO)),
    }
    assert "workbench demo --out $(DEMO)" in recipe


def blocks(img: np.ndarray, size: int = 8) -> np.ndarray:
    h, w = (img.shape[0] // size) * size, (img.shape[1] // size) * size
    grey = img[:h, :w, :3].mean(axis=2)
    return grey.reshape(h // size, size, w // size, size).mean(axis=(1, 3))


def test_the_committed_png_is_todays_drawing_of_the_committed_numbers(tmp_path):
    from matplotlib.image import imread

    section = Section("force", "", (table("force_by_terrain_rock", SUMMARY),), facts={"delta_n": delta_n()})
    [figure] = section_figures(section)
    write_png(figure.figure, tmp_path / "fresh.png")
    committed, fresh = imread(PNG), imread(tmp_path / "fresh.png")
    assert committed.shape == fresh.shape, HINT
    # 8 x 8 pixel blocks: a bar or a label that moved changes whole blocks; anti-aliasing of the
    # same text on another machine changes a block's mean by a few hundredths
    diff = np.abs(blocks(committed) - blocks(fresh))
    assert float(diff.max()) < 0.15, f"{int((diff >= 0.15).sum())} blocks differ; {HINT}"


def test_the_committed_summary_is_the_force_sections_summary_of_the_committed_runs():
    runs = table("run_f_max", RUNS).records()
    s = force_section(runs, True, {}, None, delta_n())
    fresh = s.table("force_by_terrain_rock").records()
    committed = table("force_by_terrain_rock", SUMMARY).records()
    assert [(r["terrain"], r["rock"], r["n_runs"], r["n_held"]) for r in committed] == [
        (r["terrain"], r["rock"], r["n_runs"], r["n_held"]) for r in fresh]
    for a, b in zip(committed, fresh, strict=True):
        assert a["mean_f_max_n"] == pytest.approx(b["mean_f_max_n"], rel=1e-12)
        if a["std_f_max_n"] is None:
            assert math.isnan(b["std_f_max_n"])
        else:
            assert a["std_f_max_n"] == pytest.approx(b["std_f_max_n"], rel=1e-9)


def test_the_committed_runs_are_the_seed_0_demos_and_one_of_them_is_reproduced(tmp_path):
    from workbench.app.config import IngestConfig
    from workbench.app.ingest import ingest
    from workbench.features import PushConfig
    from workbench.sim import SimConfig, simulate_experiment, truth_path, write_experiment
    from workbench.sim.experiment import plan_run, run_name
    from workbench.store import Store

    config = SimConfig()
    runs = {r["name"]: r for r in read_csv(RUNS)}
    planned = []
    for i in range(DEMO_RUNS):
        rock, terrain = plan_run(config, i)
        planned.append(run_name(terrain, rock.name, i))
    assert sorted(runs) == sorted(planned), HINT
    result = simulate_experiment(config, DEMO_SEED, CHECKED_RUN)
    bag = write_experiment(result, tmp_path / "bags", "ros2-mcap")  # the demo's bag format
    [res] = ingest([bag], tmp_path / "store", IngestConfig(), push=PushConfig())
    row = runs[planned[CHECKED_RUN]]
    assert res.run_id == row["run_id"], HINT  # byte-identical bag: the simulator and bag writer agree
    found = Store.open(tmp_path / "store").query("SELECT max(f_max_n) AS f FROM push_events").to_pylist()
    assert found[0]["f"] == pytest.approx(float(row["f_max_n"]), rel=1e-12), HINT
    truth = json.loads(truth_path(bag.parent, bag.name.split(".")[0]).read_text(encoding="utf-8"))
    assert row["outcome"] == ("moved" if truth["moved"] else "not_moved")
    assert (row["terrain"], row["rock"]) == (truth["terrain"], truth["rock"])
