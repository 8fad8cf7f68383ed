"""The local labelling web server: one page, its assets, and a small JSON API over a :class:`LabelDesk`.

Flask serves the page; every asset ships in the package and is read into memory once, so no request
path ever reaches the file system. Every request is validated: unknown runs get 404, bad values and
malformed bodies 400 (or 413, 415) with a one-line ``{"error": ...}``. Writes need a JSON body
(``Content-Type: application/json``), which a cross-site form cannot send; a request from a page of
another origin, or naming another host (DNS rebinding), gets 403.

Times in responses are integer nanoseconds as decimal strings (``"1700000000123456789"``) because
JavaScript numbers cannot hold them exactly; requests may send them as strings or integers.

API::

    GET  /api/vocabulary              allowed values and required fields
    GET  /api/version                 {"version": latest label event id} (poll it to see changes)
    GET  /api/runs                    runs with their labels, progress, version
    GET  /api/runs/<run_id>           one run: info, label, history, detected push events
    GET  /api/runs/<run_id>/trace     force magnitude trace (seconds since t0_ns)
    GET  /api/runs/<run_id>/cloud     one frame of the viewing cloud (?frame=N)
    POST /api/runs/<run_id>/labels    {"set": {field: value|null}, "version": N, "request_id": "..."}
    POST /api/runs/<run_id>/undo      {"version": N}
"""

from __future__ import annotations

import ipaddress
import json
import math
import re
import threading
from collections.abc import Callable, Collection, Mapping
from importlib import resources
from typing import Any, Final
from urllib.parse import urlsplit

from flask import Flask, Response, request
from werkzeug.exceptions import HTTPException
from werkzeug.serving import BaseWSGIServer, WSGIRequestHandler, make_server

from workbench.core import LabelError
from workbench.label.desk import LabelDesk, RunInfo, UnknownRunError
from workbench.label.vocabulary import LabelInputError
from workbench.store import Label, LabelEvent, LabelValue, WriteResult

__all__ = ["ASSETS", "LabelServer", "create_app", "is_loopback"]

ASSETS: Final[Mapping[str, str]] = {
    "index.html": "text/html; charset=utf-8",
    "app.js": "text/javascript; charset=utf-8",
    "style.css": "text/css; charset=utf-8",
}
"""Files of ``workbench/label/static`` the server ships, with their content types."""

MAX_BODY_BYTES: Final = 64 * 1024
_REQUEST_ID = re.compile(r"[A-Za-z0-9_.:\-]{1,100}")
_RUN_ID = re.compile(r"[A-Za-z0-9_.\-]{1,200}")
_DIGITS = re.compile(r"[0-9]{1,19}")


class BadRequestError(LabelInputError):
    """A request the API cannot use (answered with ``status``)."""

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _load_assets() -> dict[str, bytes]:
    folder = resources.files("workbench.label") / "static"
    return {name: (folder / name).read_bytes() for name in ASSETS}


# -- JSON shapes ---------------------------------------------------------------------------------

def _ns(value: int | None) -> str | None:
    return None if value is None else str(value)


def _finite(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _value_json(value: LabelValue) -> object:
    if isinstance(value, tuple):
        return [str(value[0]), str(value[1])]
    return value


def _label_json(label: Label, desk: LabelDesk) -> dict[str, object]:
    return {
        "run_id": label.run_id, "terrain": label.terrain, "rock": label.rock, "outcome": label.outcome,
        "valid": label.valid, "window": _value_json(label.window), "note": label.note,
        "version": label.version, "updated_at_ns": _ns(label.updated_at_ns or None), "author": label.author,
        "labelled": desk.is_labelled(label),
    }


def _event_json(event: LabelEvent) -> dict[str, object]:
    return {"id": event.id, "batch": event.batch_id, "run_id": event.run_id, "field": event.field,
            "value": _value_json(event.value), "previous": _value_json(event.previous),
            "author": event.author, "at_ns": str(event.at_ns), "undoes": event.undoes}


def _run_json(info: RunInfo) -> dict[str, object]:
    return {"run_id": info.run_id, "name": info.name, "stem": info.stem, "source_path": info.source_path,
            "format": info.format, "health": info.health, "warnings": list(info.warnings),
            "duration_s": _finite(info.duration_s), "n_frames": info.n_frames, "n_wrench": info.n_wrench,
            "start_ns": _ns(info.start_ns), "end_ns": _ns(info.end_ns)}


def _write_json(result: WriteResult, run_id: str, desk: LabelDesk) -> dict[str, object]:
    return {"label": _label_json(desk.label(run_id), desk),
            "written": [_event_json(e) for e in result.events],
            "stale": [_event_json(e) for e in result.stale], "replayed": result.replayed,
            "history": [_event_json(e) for e in desk.history(run_id)]}


# -- request parsing -----------------------------------------------------------------------------

def _body(allowed: Collection[str]) -> dict[str, Any]:
    if not request.is_json:
        raise BadRequestError("send the request body as JSON (Content-Type: application/json)", 415)
    body = request.get_json(silent=True)
    if not isinstance(body, dict):
        raise BadRequestError("the request body must be a JSON object")
    unknown = sorted(set(body) - set(allowed))
    if unknown:
        raise BadRequestError(f"unknown key {unknown[0]!r} in the request body (keys: "
                              f"{', '.join(sorted(allowed))})")
    return body


def _version(body: Mapping[str, Any]) -> int | None:
    version = body.get("version")
    if version is None:
        return None
    if isinstance(version, bool) or not isinstance(version, int) or version < 0:
        raise BadRequestError(f"'version' must be a non-negative integer or null; got {version!r}")
    return version


def _time_ns(value: object) -> int:
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return value
    if isinstance(value, str) and _DIGITS.fullmatch(value):
        return int(value)
    raise BadRequestError(f"a window time must be integer nanoseconds (a number or a string of digits); "
                     f"got {str(value)[:40]!r}")


def _field_value(name: str, value: object) -> object:
    if name == "window" and value is not None:
        if not isinstance(value, list) or len(value) != 2:
            raise BadRequestError(f"'window' must be [start_ns, end_ns] or null; got {str(value)[:60]}")
        return (_time_ns(value[0]), _time_ns(value[1]))
    return value


# -- the app -------------------------------------------------------------------------------------

def create_app(desk: LabelDesk, *, author: str, allowed_hosts: Collection[str] | None = None) -> Flask:
    """The Flask app of the labelling page over ``desk``; writes are recorded with ``author``.

    ``allowed_hosts``: host names the ``Host`` header may carry (None: any, for a server bound to a
    non-loopback address on purpose).
    """
    app = Flask("workbench.label", static_folder=None)
    app.config["MAX_CONTENT_LENGTH"] = MAX_BODY_BYTES
    app.json.sort_keys = False  # type: ignore[attr-defined]
    assets = _load_assets()
    hosts = None if allowed_hosts is None else frozenset(allowed_hosts)

    def fail(message: str, status: int) -> Response:
        return Response(json.dumps({"error": message}), status=status, content_type="application/json")

    @app.errorhandler(LabelError)
    def _label_error(err: LabelError) -> Response:
        if isinstance(err, BadRequestError):
            return fail(str(err), err.status)
        if isinstance(err, UnknownRunError):
            return fail(str(err), 404)
        return fail(str(err), 400 if isinstance(err, LabelInputError) else 409)

    @app.errorhandler(HTTPException)
    def _http_error(err: HTTPException) -> Response:
        text = {404: "no such page or API route", 405: "method not allowed on this route",
                413: f"request body larger than {MAX_BODY_BYTES} bytes"}.get(err.code or 500, err.name)
        return fail(text, err.code or 500)

    @app.before_request
    def _check_origin() -> Response | None:
        if hosts is not None:
            host = request.host.rsplit(":", 1)[0] if not request.host.startswith("[") \
                else request.host.split("]")[0] + "]"
            if host not in hosts:
                return fail(f"host {host!r} is not served here", 403)
        origin = request.headers.get("Origin")
        if origin and urlsplit(origin).netloc != request.host:
            return fail("requests from other sites are refused", 403)
        return None

    @app.after_request
    def _headers(resp: Response) -> Response:
        resp.headers["X-Content-Type-Options"] = "nosniff"
        resp.headers["Cache-Control"] = "no-store"
        resp.headers["Content-Security-Policy"] = ("default-src 'self'; img-src 'self' data:; "
                                                   "style-src 'self'; script-src 'self'")
        return resp

    def asset(name: str) -> Response:
        return Response(assets[name], content_type=ASSETS[name])

    @app.get("/")
    def _index() -> Response:
        return asset("index.html")

    @app.get("/static/<name>")
    def _static(name: str) -> Response:
        if name not in assets or name == "index.html":
            return fail("no such asset", 404)
        return asset(name)

    def run_of(run_id: str) -> RunInfo:
        if not _RUN_ID.fullmatch(run_id):
            raise UnknownRunError(f"{run_id[:80]!r} is not a run id")
        return desk.run(run_id)

    @app.get("/api/vocabulary")
    def _vocabulary() -> dict[str, object]:
        return desk.vocabulary.as_json()

    @app.get("/api/version")
    def _global_version() -> dict[str, object]:
        return {"version": desk.version()}

    @app.get("/api/runs")
    def _runs() -> dict[str, object]:
        version = desk.version()
        labels = desk.labels()
        rows = []
        for info in desk.runs():
            label = labels.get(info.run_id, Label(info.run_id))
            rows.append({**_run_json(info), "label": _label_json(label, desk)})
        done = sum(1 for info in desk.runs() if desk.is_labelled(labels.get(info.run_id)))
        return {"runs": rows, "progress": {"labelled": done, "total": len(rows)}, "version": version,
                "store": str(desk.store.root), "author": author}

    @app.get("/api/runs/<run_id>")
    def _run(run_id: str) -> dict[str, object]:
        info = run_of(run_id)
        return {"run": _run_json(info), "label": _label_json(desk.label(run_id), desk),
                "history": [_event_json(e) for e in desk.history(run_id)],
                "export_command": desk.export_command(run_id)}

    @app.get("/api/runs/<run_id>/trace")
    def _trace(run_id: str) -> dict[str, object]:
        run_of(run_id)
        trace = desk.trace(run_id)
        t0 = trace.t0_ns

        def rel(ns: int | None) -> float | None:
            return None if ns is None else round((ns - t0) / 1e9, 6)

        return {"topic": trace.topic, "t0_ns": str(t0), "n_samples": trace.n_samples,
                "t_s": [round(float(t), 5) for t in trace.t_s],
                "force_n": [_finite(round(float(f), 3)) for f in trace.force_n],
                "push_events": [{"event": m.event, "onset_s": rel(m.onset_ns), "peak_s": rel(m.peak_ns),
                                 "end_s": rel(m.end_ns), "f_max_n": _finite(m.f_max_n),
                                 "outcome_guess": m.outcome_guess}
                                for m in desk.push_events(run_id, trace.topic)]}

    @app.get("/api/runs/<run_id>/cloud")
    def _cloud(run_id: str) -> dict[str, object]:
        run_of(run_id)
        frame_arg = request.args.get("frame")
        frame = None
        if frame_arg is not None:
            if not _DIGITS.fullmatch(frame_arg) or len(frame_arg) > 9:
                raise BadRequestError(f"'frame' must be a frame index (a non-negative integer); got "
                                      f"{frame_arg[:20]!r}")
            frame = int(frame_arg)
        cloud = desk.cloud(run_id, frame)
        return {"frame_index": cloud.frame_index, "frames": list(cloud.frames), "topic": cloud.topic,
                "stamp_ns": _ns(cloud.stamp_ns), "frame_id": cloud.frame_id,
                "source_frame_id": cloud.source_frame_id, "n_points": cloud.n_points,
                "points": [round(float(v), 3) for v in cloud.xyz.reshape(-1)],
                "classes": [int(c) for c in cloud.classes],
                "target": None if cloud.target is None else {k: _finite(v) for k, v in cloud.target.items()},
                "obstacles": [{k: _finite(v) for k, v in o.items()} for o in cloud.obstacles]}

    @app.post("/api/runs/<run_id>/labels")
    def _set(run_id: str) -> dict[str, object]:
        run_of(run_id)
        body = _body(("set", "version", "request_id"))
        values = body.get("set")
        if not isinstance(values, dict) or not values:
            raise BadRequestError("'set' must be an object of label fields to values (null unsets)")
        version = _version(body)
        request_id = body.get("request_id")
        if request_id is not None and not (isinstance(request_id, str) and _REQUEST_ID.fullmatch(request_id)):
            raise BadRequestError("'request_id' must be 1 to 100 letters, digits or '_.:-'")
        changes = [desk.change(run_id, str(name), _field_value(str(name), value))
                   for name, value in values.items()]
        result = desk.write(changes, author=author, source="web",
                            expected=None if version is None else {run_id: version},
                            client_key=None if request_id is None else f"web:{request_id}")
        return _write_json(result, run_id, desk)

    @app.post("/api/runs/<run_id>/undo")
    def _undo(run_id: str) -> dict[str, object]:
        run_of(run_id)
        body = _body(("version",))
        result = desk.undo(run_id, author=author, expected=_version(body))
        return _write_json(result, run_id, desk)

    return app


class _QuietHandler(WSGIRequestHandler):
    """Logs failed requests only (the page polls; a line per poll would bury what matters)."""

    def log_request(self, code: int | str = "-", size: int | str = "-") -> None:
        if str(code).startswith(("4", "5")):
            super().log_request(code, size)


class LabelServer:
    """The labelling page served on ``host:port`` (port 0: a free one); a context manager.

    :meth:`serve_forever` blocks (the command line), :meth:`start` serves from a background thread
    (tests); :attr:`url` is the address to open.
    """

    def __init__(self, desk: LabelDesk, *, author: str, host: str = "127.0.0.1", port: int = 0) -> None:
        allowed = {"localhost", "127.0.0.1", "[::1]", host} if is_loopback(host) else None
        self.app = create_app(desk, author=author, allowed_hosts=allowed)
        try:
            self._server: BaseWSGIServer = make_server(host, port, self.app, threaded=True,
                                                       request_handler=_QuietHandler)
        except OSError as err:
            raise LabelError(f"cannot serve the labelling page on {host}:{port} ({err.strerror}); pick "
                             "another --port") from err
        self.host = host
        self.port = int(self._server.server_port)
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def serve_forever(self, on_ready: Callable[[str], None] | None = None) -> None:
        """Serve until interrupted (KeyboardInterrupt propagates after the socket is closed)."""
        if on_ready is not None:
            on_ready(self.url)
        try:
            self._server.serve_forever()
        finally:
            self._server.server_close()

    def start(self) -> LabelServer:
        """Serve from a daemon thread; :meth:`close` stops it."""
        self._thread = threading.Thread(target=self._server.serve_forever, name="label-server", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving and release the port."""
        if self._thread is not None:
            self._server.shutdown()
            self._thread.join()
            self._thread = None
        self._server.server_close()

    def __enter__(self) -> LabelServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
