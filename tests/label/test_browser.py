"""The labelling page in real headless Chromium: keyboard labelling, dragging a push window, reloading,
and edits made elsewhere while the page is open. Screenshots go to test-output/label/."""

from __future__ import annotations

import importlib.util
import itertools
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from feature_rows import write_features_row

from workbench.label import LabelDesk, LabelServer
from workbench.store import TABLES, Store

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]

pytestmark = [
    pytest.mark.skipif(not CHROMIUM.exists(),
                       reason=f"{CHROMIUM} missing: install Debian's chromium package"),
    pytest.mark.skipif(importlib.util.find_spec("playwright") is None,
                       reason="playwright missing: pip install playwright (it drives /usr/bin/chromium)"),
    pytest.mark.slow,
]


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield chromium
        chromium.close()


class Page:
    """A page of the labelling app that records every console error, page error and failed request.

    The page's Content-Security-Policy forbids eval, so the test waits with selectors only.
    """

    def __init__(self, browser: Any, url: str) -> None:
        self.page = browser.new_page(viewport={"width": 1400, "height": 1000})
        self.page.set_default_timeout(30_000)  # generous: the machine may be busy
        self.errors: list[str] = []
        self.page.on("console", lambda m: self.errors.append(f"console {m.type}: {m.text}")
                     if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"page error: {e}"))
        self.page.on("response", lambda r: self.errors.append(f"HTTP {r.status} {r.url}")
                     if r.status >= 400 else None)
        self.open(url)

    def open(self, url: str) -> None:
        self.page.goto(url)
        self.page.wait_for_selector("body[data-ready=true]")

    def current(self) -> str:
        return str(self.page.locator("#runs tr.current").get_attribute("data-run"))

    def key(self, *keys: str) -> None:
        for k in keys:
            self.page.keyboard.press(k)

    def shot(self, folder: Path, name: str) -> None:
        self.page.screenshot(path=str(folder / f"{name}.png"), full_page=True)


@pytest.fixture
def served(sim_store: Path) -> Iterator[tuple[LabelDesk, LabelServer]]:
    desk = LabelDesk(Store.open(sim_store))
    with LabelServer(desk, author="tester@web").start() as server:
        yield desk, server


def test_runs_are_labelled_with_the_keyboard_a_window_dragged_and_both_survive_a_reload(
        browser: Any, served: tuple[LabelDesk, LabelServer], screenshots: Path) -> None:
    desk, server = served
    third = desk.runs()[2]
    if "push_events" in TABLES and third.start_ns is not None:  # a detected push to mark on the trace
        write_features_row(desk.store, third.run_id, "push_events", "push1", topic="/ft_sensor/wrench",
                           onset_ns=third.start_ns + 5_800_000_000, peak_ns=third.start_ns + 6_300_000_000,
                           end_ns=third.start_ns + 9_500_000_000, f_max_n=22.0, outcome_guess="moved")
    centre = desk.cloud(third.run_id, 0).xyz.mean(axis=0)  # a target obstacle in the middle of frame 0
    write_features_row(desk.store, third.run_id, "obstacles", "cfg1", topic="/camera/points", frame_index=0,
                       is_target=True, vpp_class="P", cx=float(centre[0]), cy=float(centre[1]),
                       cz=float(centre[2]), dx=0.4, dy=0.4, dz=0.4, volume_m3=0.064, g=0.61)
    page = Page(browser, server.url)
    p = page.page
    assert p.locator("#progress-text").inner_text() == "0 of 4 labelled"
    page.shot(screenshots, "01-opened")

    pressed = [("1", "m", "flat", "moved"), ("2", "n", "uphill", "not_moved"),
               ("3", "u", "downhill", "unclear")]
    labelled = []
    for i, (terrain_key, outcome_key, _terrain, _outcome) in enumerate(pressed):
        run_id = page.current()
        page.key(terrain_key, outcome_key, "r")
        p.keyboard.type(f"rock{i}")
        page.key("Enter")
        p.wait_for_selector(f'#runs tr.current.labelled[data-run="{run_id}"]')
        labelled.append(run_id)
        page.key("j")
        p.wait_for_selector(f'#runs tr.current:not([data-run="{run_id}"])')
    assert p.locator("#progress-text").inner_text() == "3 of 4 labelled"
    for run_id, (_, _, terrain, outcome), i in zip(labelled, pressed, range(3), strict=True):
        label = desk.label(run_id)
        assert (label.terrain, label.outcome, label.rock, label.author) == (terrain, outcome, f"rock{i}",
                                                                              "tester@web")
    page.shot(screenshots, "02-three-runs-labelled")

    page.key("k")  # back to the third run, then drag over 30 % .. 60 % of the plot
    p.wait_for_selector(f'#runs tr.current[data-run="{labelled[2]}"]')
    p.wait_for_selector(f'#trace[data-run="{labelled[2]}"] polyline.force')  # this run's trace is drawn
    if "push_events" in TABLES:
        assert p.locator("#trace line.onset").count() == p.locator("#trace circle.peak").count() == 1
        assert "looks moved" in p.locator("#trace-note").inner_text()
    p.wait_for_selector("#target th")  # the target obstacle's features and VPP class are listed
    assert "vpp_class" in p.locator("#target").inner_text()
    box = p.locator("#trace").bounding_box()
    y = box["y"] + box["height"] / 2
    p.mouse.move(box["x"] + 0.3 * box["width"], y)
    p.mouse.down()
    p.mouse.move(box["x"] + 0.6 * box["width"], y, steps=8)
    p.mouse.up()
    p.wait_for_selector("#trace rect.window")
    assert p.locator("#window-text").inner_text().endswith(" s")
    window = desk.label(labelled[2]).window
    info = desk.run(labelled[2])
    assert window is not None
    assert info.start_ns is not None
    assert info.end_ns is not None
    span = info.end_ns - info.start_ns
    assert info.start_ns < window[0] < window[1] < info.end_ns
    assert 0.2 * span < window[1] - window[0] < 0.4 * span  # about the 30 % dragged over
    page.shot(screenshots, "03-window-dragged")

    p.reload()
    p.wait_for_selector("body[data-ready=true]")
    assert page.current() == labelled[2]
    assert p.locator("#progress-text").inner_text() == "3 of 4 labelled"
    p.wait_for_selector("#trace rect.window")
    assert p.locator("#window-text").inner_text().endswith(" s")
    cells = [p.locator(f'#runs tr[data-run="{r}"] td').all_inner_texts() for r in labelled]
    assert [c[1:4] for c in cells] == [["flat", "rock0", "moved"], ["uphill", "rock1", "not_moved"],
                                       ["downhill", "rock2", "unclear"]]
    assert p.locator("#outcome-buttons button.on").inner_text().endswith("unclear")
    page.shot(screenshots, "04-reloaded")
    assert page.errors == []


def test_an_edit_from_the_command_line_shows_up_on_the_open_page(
        browser: Any, served: tuple[LabelDesk, LabelServer], screenshots: Path,
        cli: Callable[..., Any]) -> None:
    desk, server = served
    page = Page(browser, server.url)
    p = page.page
    run_id = page.current()
    page.key("1")
    p.wait_for_selector("#terrain-buttons button.on")
    res = cli("label", "set", run_id, "--outcome", "not_moved", "--note", "from the CLI", "--store",
              desk.store.root, "--author", "cli-user")
    assert res.code == 0, res.err
    p.wait_for_selector("#banner.warn")  # the page polls, sees the change and says so
    assert "changed elsewhere" in p.locator("#banner-text").inner_text()
    assert "cli-user" in p.locator("#banner-text").inner_text()
    assert p.locator("#outcome-buttons button.on").inner_text().endswith("not moved")
    assert p.locator("#note").input_value() == "from the CLI"
    page.shot(screenshots, "05-command-line-edit-seen")
    assert page.errors == []


def test_a_stale_form_saves_on_top_and_is_told_what_it_missed(
        browser: Any, served: tuple[LabelDesk, LabelServer], screenshots: Path,
        cli: Callable[..., Any]) -> None:
    desk, server = served
    page = Page(browser, f"{server.url}?poll=0")  # no polling: only the write itself can notice
    p = page.page
    run_id = page.current()
    cli("label", "set", run_id, "--rock", "cli-rock", "--store", desk.store.root, "--author", "cli-user")
    page.key("2")
    p.wait_for_selector("#banner.warn")
    text = p.locator("#banner-text").inner_text()
    assert "changed elsewhere before your change" in text
    assert "rock" in text
    assert p.locator("#rock").input_value() == "cli-rock"  # the form now shows both edits
    label = desk.label(run_id)
    assert (label.terrain, label.rock) == ("uphill", "cli-rock")
    assert [e.author for e in desk.history(run_id)] == ["cli-user", "tester@web"]
    page.shot(screenshots, "06-stale-form-told")
    assert page.errors == []


def _nice_steps(labels: list[str]) -> tuple[float, list[float]]:
    """The common step of axis tick labels (numbers, a unit allowed after a space), and the values."""
    values = [float(t.split()[0]) for t in labels]
    steps = {round(b - a, 9) for a, b in itertools.pairwise(values)}
    assert len(steps) == 1, labels  # evenly spaced
    [step] = steps
    mantissa = step / 10 ** math.floor(math.log10(step))
    assert round(mantissa, 6) in (1.0, 2.0, 2.5, 5.0), labels  # a nice step: 1, 2, 2.5 or 5 x 10^k
    assert all(abs(v / step - round(v / step)) < 1e-6 for v in values), labels  # on multiples of it
    return step, values


def test_the_page_shows_every_column_integers_as_integers_nice_ticks_and_cloud_axes_in_metres(
        browser: Any, served: tuple[LabelDesk, LabelServer], screenshots: Path,
        cli: Callable[..., Any]) -> None:
    width = 1000  # the runs pane at its narrowest (420 px): the health column used to be cut off from here up
    desk, server = served
    for other in desk.runs()[1:]:  # the widest labels there are, so the columns take their most room
        res = cli("label", "set", other.run_id, "--terrain", "downhill", "--outcome", "not_moved", "--rock",
                  "rock12", "--invalid", "--store", desk.store.root)
        assert res.code == 0, res.err
    run = desk.runs()[0]
    centre = desk.cloud(run.run_id, 0).xyz.mean(axis=0)
    write_features_row(desk.store, run.run_id, "obstacles", "cfg1", topic="/camera/points", frame_index=0,
                       is_target=True, vpp_class="P", cx=float(centre[0]), cy=float(centre[1]),
                       cz=float(centre[2]), dx=0.4, dy=0.4, dz=0.4, volume_m3=0.064, n_points=73)
    page = Page(browser, f"{server.url}?poll=0#run={run.run_id}")
    p = page.page
    p.set_viewport_size({"width": width, "height": 900})
    p.wait_for_selector(f'#trace[data-run="{run.run_id}"] polyline.force')
    p.wait_for_selector("#target th")
    page.shot(screenshots, f"07-axes-and-columns-{width}")

    wrap = p.locator(".table-wrap")
    assert wrap.evaluate("e => e.scrollWidth <= e.clientWidth"), "the runs table scrolls sideways"
    right = wrap.bounding_box()["x"] + wrap.bounding_box()["width"]
    for cell in [p.locator("#runs thead th").last, *p.locator("#runs tbody tr td:last-child").all()]:
        box = cell.bounding_box()
        assert box["x"] + box["width"] <= right + 0.5, "the health column is cut off"
        assert cell.evaluate("e => e.scrollWidth <= e.clientWidth")
    assert p.locator("#runs tbody tr td:last-child").all_inner_texts() == ["ok"] * 4

    features = dict(zip(p.locator("#target th").all_inner_texts(), p.locator("#target td").all_inner_texts(),
                        strict=True))
    assert features["n_points"] == "73"
    assert features["dx"] == "0.4000"

    force_max = float(desk.trace(run.run_id).force_n.max())
    step, forces = _nice_steps(p.locator("#trace text.force-tick").all_text_contents())
    assert forces[0] == 0
    assert forces[-1] >= force_max > forces[-1] - step  # the axis ends at the first tick above the data
    times = p.locator("#trace text.time-tick").all_text_contents()
    assert all(t.endswith(" s") for t in times)
    assert _nice_steps(times)[1][0] == 0

    for view, (across, up) in (("top", ("x", "y")), ("side", ("x", "z"))):
        canvas = p.locator(f"#cloud-{view}")
        _nice_steps(str(canvas.get_attribute("data-ticks-a")).split())
        _nice_steps(str(canvas.get_attribute("data-ticks-b")).split())
        label = str(canvas.get_attribute("aria-label"))
        assert label.startswith(f"{across} from "), label
        assert f" m, {up} from " in label, label
    assert page.errors == []
