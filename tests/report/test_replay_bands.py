"""The replay section of ensemble replays (issue 17): the band of a held and a moved push, the
moved pushes' band coverage and each run's P(moved), and the ensemble rows as a table; built from
constructed rows (no twin is run)."""

from __future__ import annotations

from workbench.report import choose_band_runs, choose_replays, replay_section, section_figures


def ensemble_row(run: str, moved: bool, coverage: float, p_moved: float, status: str = "ok") -> dict:
    return {"run_id": run, "params_hash": f"p-{run}", "status": status, "rmse_n": 1.0, "ensemble_k": 16,
            "band_coverage": coverage, "band_width_n": 2.0, "p_moved": p_moved, "peak_crps_n": 0.5,
            "plateau_crps_n": 0.3, "nrmse_50ms": 0.02, "moved_log": moved, "moved_sim": moved}


ENSEMBLE = [
    ensemble_row("h1", False, 1.0, 0.0),
    ensemble_row("h2", False, 0.9, 0.1),
    ensemble_row("h3", False, 0.95, 0.2),
    ensemble_row("m1", True, 0.5, 0.9),
    ensemble_row("m2", True, 0.8, 1.0),
    ensemble_row("m3", True, 0.7, 0.7),
    ensemble_row("m4", True, 0.95, 0.8),
    ensemble_row("mx", True, 0.75, 0.8, status="failed"),
]


def band_samples(run: str) -> list[dict]:
    return [{"stamp_ns": i * 10_000_000, "f_log_n": float(i), "f_q05_n": i - 1.0, "f_q50_n": float(i),
             "f_q95_n": i + 1.0} for i in range(50)]


def single_samples(run: str) -> list[dict]:
    return [{"stamp_ns": i * 10_000_000, "f_log_n": float(i), "f_sim_n": i + 0.5} for i in range(50)]


def section(rows: list[dict], ensemble: list[dict]):
    chosen = choose_replays(rows, 4)
    band_chosen = choose_band_runs(ensemble)
    return replay_section(
        rows, chosen, {r: single_samples(r) for r, _ in chosen}, trace_points=20, max_traces=4,
        names={r["run_id"]: f"bag_{r['run_id']}" for r in rows}, ensemble=ensemble, band_chosen=band_chosen,
        band_samples={r: band_samples(r) for r, _ in band_chosen},
    )


def test_the_bands_drawn_are_the_held_and_the_moved_push_of_median_band_coverage():
    assert choose_band_runs(ENSEMBLE) == [("h3", "p-h3"), ("m3", "p-m3")]  # failed mx is left out
    assert choose_band_runs([r for r in ENSEMBLE if r["moved_log"]]) == [("m3", "p-m3")]


def test_an_ensemble_store_gives_the_band_figure_the_coverage_figure_and_the_ensemble_table():
    s = section(ENSEMBLE, ENSEMBLE)
    assert s.missing is None
    table = s.table("replay_ensemble")
    assert table.n_rows == 7
    assert list(table.columns)[:9] == ["run_id", "name", "ensemble_k", "band_coverage", "band_width_n",
                                       "p_moved", "peak_crps_n", "plateau_crps_n", "nrmse_50ms"]
    assert "ensemble_k,band_coverage" in table.to_csv().splitlines()[0]
    bands = s.table("replay_bands").records()
    drawn = {(r["run_id"], r["moved_log"]) for r in bands}
    assert drawn == {("h3", False), ("m3", True)}  # one held, one moved
    assert max(len([r for r in bands if r["run_id"] == run]) for run, _ in drawn) <= 20
    assert "2 of 4 at or above 0.75" in s.caption
    assert "in 7 of 7" in s.caption
    figs = {f.name: f for f in section_figures(s)}
    assert set(figs) == {"replay_traces", "replay_bands", "replay_coverage"}
    panels = figs["replay_bands"].figure.get_axes()
    assert [ax.get_title().split(":")[0] for ax in panels] == ["held", "moved"]
    assert all(ax.collections for ax in panels)  # the shaded band
    hist, strip = figs["replay_coverage"].figure.get_axes()
    assert sum(p.get_height() for p in hist.patches) == 4  # the compared moved pushes
    assert any(list(line.get_xdata()) == [0.75, 0.75] for line in hist.lines)
    assert sum(len(c.get_offsets()) for c in strip.collections) == 7


def test_a_store_of_single_twin_replays_keeps_todays_figure_only():
    rows = [{"run_id": r, "params_hash": "p", "status": "ok", "rmse_n": 1.0} for r in ("a", "b")]
    s = section(rows, [])
    assert {t.name for t in s.tables} == {"replay_metrics", "replay_traces"}
    assert "Ensemble" not in s.caption
    assert [f.name for f in section_figures(s)] == ["replay_traces"]
    assert choose_band_runs([]) == []
