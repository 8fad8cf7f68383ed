"""The labelling server's JSON API: every request validated, writes safe under concurrent use."""

from __future__ import annotations

import json
import shlex
from collections.abc import Iterator
from pathlib import Path
from urllib.error import HTTPError
from urllib.request import Request, urlopen

import pytest
from flask.testing import FlaskClient

from workbench.label import LabelDesk, LabelServer, create_app
from workbench.store import LabelChange, Store


@pytest.fixture
def desk(store_root: Path) -> LabelDesk:
    return LabelDesk(Store.open(store_root))


@pytest.fixture
def client(desk: LabelDesk) -> FlaskClient:
    return create_app(desk, author="tester@web", allowed_hosts={"localhost"}).test_client()


@pytest.fixture
def run_id(desk: LabelDesk) -> str:
    return desk.runs()[0].run_id


def post(client: FlaskClient, path: str, body: object) -> tuple[int, dict[str, object]]:
    resp = client.post(path, json=body)
    return resp.status_code, resp.get_json()


def test_the_page_and_its_assets_come_from_the_package(client: FlaskClient) -> None:
    page = client.get("/")
    assert page.status_code == 200
    assert b'<script src="/static/app.js"' in page.data
    assert "script-src 'self'" in page.headers["Content-Security-Policy"]
    for name, kind in (("app.js", "javascript"), ("style.css", "css")):
        resp = client.get(f"/static/{name}")
        assert resp.status_code == 200
        assert kind in resp.content_type


@pytest.mark.parametrize("path", ["/static/../desk.py", "/static/..%2Fdesk.py", "/static/desk.py",
                                  "/static/%2Fetc%2Fpasswd", "/etc/passwd", "/api/runs/..%2F..%2Fstore.json"])
def test_request_paths_never_reach_the_file_system(client: FlaskClient, path: str) -> None:
    resp = client.get(path)
    assert resp.status_code == 404
    assert "error" in resp.get_json()


def test_the_runs_list_has_labels_progress_and_a_version(client: FlaskClient, desk: LabelDesk,
                                                         run_id: str) -> None:
    values = (("terrain", "flat"), ("rock", "r1"), ("outcome", "moved"))
    desk.write([desk.change(run_id, f, v) for f, v in values], author="cli", source="test")
    data = client.get("/api/runs").get_json()
    assert data["progress"] == {"labelled": 1, "total": 4}
    assert data["version"] == 3
    row = next(r for r in data["runs"] if r["run_id"] == run_id)
    assert (row["label"]["terrain"], row["label"]["labelled"]) == ("flat", True)


def test_a_label_write_saves_at_once_and_returns_the_label_and_history(client: FlaskClient, desk: LabelDesk,
                                                                       run_id: str) -> None:
    code, data = post(client, f"/api/runs/{run_id}/labels", {"set": {"terrain": "uphill", "valid": False}})
    assert code == 200
    assert data["label"]["terrain"] == "uphill"  # type: ignore[index]
    assert [e["author"] for e in data["history"]] == ["tester@web"] * 2  # type: ignore[union-attr]
    assert desk.label(run_id).valid is False


def test_window_times_travel_as_strings_and_keep_every_nanosecond(client: FlaskClient, desk: LabelDesk,
                                                                 run_id: str) -> None:
    window = ["1700000000123456789", "1700000001987654321"]
    code, data = post(client, f"/api/runs/{run_id}/labels", {"set": {"window": window}})
    assert code == 200
    assert data["label"]["window"] == window  # type: ignore[index]
    assert desk.label(run_id).window == (1700000000123456789, 1700000001987654321)


@pytest.mark.parametrize(("body", "status", "message"), [
    ({"set": {"terrain": "steep"}}, 400, "allowed flat, uphill, downhill"),
    ({"set": {"colour": "red"}}, 400, "unknown label field"),
    ({"set": {"window": ["5", "1"]}}, 400, "START < END"),
    ({"set": {"window": "soon"}}, 400, "[start_ns, end_ns]"),
    ({"set": {"valid": "yes"}}, 400, "true or false"),
    ({"set": {}}, 400, "'set' must be"),
    ({"set": {"note": "x"}, "extra": 1}, 400, "unknown key 'extra'"),
    ({"set": {"note": "x"}, "version": -1}, 400, "non-negative"),
    ({"set": {"note": "x"}, "request_id": "../../x y"}, 400, "request_id"),
    ([1, 2], 400, "JSON object"),
])
def test_bad_values_and_malformed_bodies_get_a_4xx_with_a_message(client: FlaskClient, desk: LabelDesk,
                                                                 run_id: str, body: object, status: int,
                                                                 message: str) -> None:
    code, data = post(client, f"/api/runs/{run_id}/labels", body)
    assert code == status
    assert message in str(data["error"])
    assert desk.history() == []


def test_unknown_runs_non_json_and_oversized_bodies_are_refused(client: FlaskClient, run_id: str) -> None:
    code, data = post(client, "/api/runs/0123456789abcdef01234567/labels", {"set": {"note": "x"}})
    assert code == 404
    assert "no run" in str(data["error"])
    assert client.get("/api/runs/nope/trace").status_code == 404
    assert client.post(f"/api/runs/{run_id}/labels", data="{not json", content_type="application/json"
                       ).status_code == 400
    assert client.post(f"/api/runs/{run_id}/labels", data="terrain=flat",
                       content_type="application/x-www-form-urlencoded").status_code == 415
    big = json.dumps({"set": {"note": "x" * 100_000}})
    assert client.post(f"/api/runs/{run_id}/labels", data=big, content_type="application/json"
                       ).status_code == 413
    assert client.get(f"/api/runs/{run_id}/labels").status_code == 405
    assert client.get(f"/api/runs/{run_id}/cloud?frame=-1").status_code == 400


def test_requests_from_other_sites_or_for_other_hosts_are_refused(client: FlaskClient, run_id: str) -> None:
    other_site = client.post(f"/api/runs/{run_id}/labels", json={"set": {"note": "x"}},
                             headers={"Origin": "http://evil.example"})
    assert other_site.status_code == 403
    rebound = client.get("/api/runs", headers={"Host": "evil.example"})
    assert rebound.status_code == 403
    same_site = client.post(f"/api/runs/{run_id}/labels", json={"set": {"note": "x"}},
                            headers={"Origin": "http://localhost"})
    assert same_site.status_code == 200


def test_a_stale_form_is_told_what_changed_and_no_edit_is_lost(client: FlaskClient, desk: LabelDesk,
                                                               run_id: str) -> None:
    _, first = post(client, f"/api/runs/{run_id}/labels", {"set": {"terrain": "flat"}, "version": 0})
    seen = first["label"]["version"]  # type: ignore[index]
    desk.write([LabelChange(run_id, "outcome", "moved")], author="cli", source="cli set")
    code, data = post(client, f"/api/runs/{run_id}/labels", {"set": {"rock": "r9"}, "version": seen})
    assert code == 200
    assert [(e["author"], e["field"], e["value"]) for e in data["stale"]] == [("cli", "outcome", "moved")]  # type: ignore[union-attr]
    label = desk.label(run_id)
    assert (label.terrain, label.outcome, label.rock) == ("flat", "moved", "r9")


def test_a_retried_request_is_applied_once(client: FlaskClient, desk: LabelDesk, run_id: str) -> None:
    body = {"set": {"note": "hello"}, "request_id": "req-1"}
    post(client, f"/api/runs/{run_id}/labels", body)
    desk.write([LabelChange(run_id, "note", "changed since")], author="cli", source="cli set")
    _, again = post(client, f"/api/runs/{run_id}/labels", body)
    assert again["replayed"] is True
    assert desk.label(run_id).note == "changed since"
    assert len(desk.history(run_id)) == 2


def test_undo_reverts_the_last_change_and_says_when_nothing_is_left(client: FlaskClient, run_id: str) -> None:
    post(client, f"/api/runs/{run_id}/labels", {"set": {"terrain": "flat"}})
    code, data = post(client, f"/api/runs/{run_id}/undo", {})
    assert code == 200
    assert data["label"]["terrain"] is None  # type: ignore[index]
    code, data = post(client, f"/api/runs/{run_id}/undo", {})
    assert code == 409
    assert "no label change left to undo" in str(data["error"])


def test_the_trace_and_cloud_endpoints_give_plottable_data(client: FlaskClient, desk: LabelDesk,
                                                           run_id: str) -> None:
    trace = client.get(f"/api/runs/{run_id}/trace").get_json()
    assert trace["n_samples"] == 400
    assert len(trace["t_s"]) == len(trace["force_n"]) > 0
    assert int(trace["t0_ns"]) == desk.run(run_id).start_ns
    cloud = client.get(f"/api/runs/{run_id}/cloud?frame=1").get_json()
    assert cloud["frame_index"] == 1
    assert cloud["frames"] == [0, 1]
    assert len(cloud["points"]) == 3 * len(cloud["classes"]) == 3 * 200


def test_each_run_links_to_the_command_that_exports_it_for_foxglove(
        client: FlaskClient, desk: LabelDesk, run_id: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from workbench.cli.main import main

    command = client.get(f"/api/runs/{run_id}").get_json()["export_command"]
    words = shlex.split(command)
    name = desk.run(run_id).stem
    assert words[:2] == ["workbench", "export-mcap"]
    assert words[2] == name
    assert words[words.index("--store") + 1] == str(desk.store.root)
    monkeypatch.chdir(tmp_path)  # the command writes to ./exports
    with pytest.raises(SystemExit) as exc:
        main(words[1:])
    assert exc.value.code == 0, capsys.readouterr().err
    assert (tmp_path / "exports" / f"{name}.mcap").is_file()
    assert (tmp_path / "exports" / "foxglove_layout.json").is_file()


@pytest.fixture
def server(desk: LabelDesk) -> Iterator[LabelServer]:
    with LabelServer(desk, author="tester@web").start() as srv:
        yield srv


def test_the_server_binds_to_this_machine_and_answers_over_http(server: LabelServer, run_id: str) -> None:
    assert server.url.startswith("http://127.0.0.1:")
    req = Request(f"{server.url}api/runs/{run_id}/labels", method="POST",
                  data=json.dumps({"set": {"terrain": "downhill"}}).encode(),
                  headers={"Content-Type": "application/json"})
    with urlopen(req, timeout=10) as resp:
        assert json.load(resp)["label"]["terrain"] == "downhill"
    with pytest.raises(HTTPError) as err:
        urlopen(f"{server.url}api/runs/unknown", timeout=10)
    assert err.value.code == 404
