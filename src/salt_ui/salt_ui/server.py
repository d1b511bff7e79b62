"""HTTP front of the label model: the bundled page, a small JSON API and binary point buffers.

Stdlib only (ThreadingHTTPServer). Hardening: loopback bind by default, Host header checked
(a web page elsewhere cannot reach the API through DNS rebinding), POST bodies must be JSON
objects sent as application/json (a cross-site form cannot post one without a CORS preflight,
which this server never grants), bounded body size, static files only from the bundle folder.
"""

from __future__ import annotations

import json
import mimetypes
import threading
import time
import traceback
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, unquote, urlsplit

from .classes import LabelClass
from .model import EditError, LabelModel
from .sequence import SequenceLayout, load_sequence

STATIC_DIR = Path(__file__).resolve().parent / "static"
MAX_BODY_BYTES = 64 << 20
LOOPBACK_NAMES = {"127.0.0.1", "localhost", "::1", "[::1]"}

NOT_BUILT_PAGE = b"""<!doctype html><meta charset="utf-8"><title>salt ui</title>
<body style="font:16px sans-serif;background:#111;color:#eee;padding:2em">
<h1>salt ui: the front-end is not built</h1>
<p>Run <code>src/salt_ui/build.sh</code> (npm ci + esbuild, no internet needed after npm ci)
and reload this page.</p></body>"""


class RequestError(Exception):
    def __init__(self, status: HTTPStatus, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


class AppState:
    """Loads the sequence in a background thread so the URL is up at once; the page polls /api/info."""

    def __init__(self, layout: SequenceLayout, classes: list[LabelClass], voxel_size: float,
                 min_instance_points: int) -> None:
        self.layout = layout
        self.classes = classes
        self.voxel_size = voxel_size
        self.min_instance_points = min_instance_points
        self.model: LabelModel | None = None
        self.progress = 0.0
        self.error: str | None = None
        self.load_s: float | None = None
        self.load_cpu_s: float | None = None
        self.started = time.perf_counter()
        self.ready = threading.Event()

    def load(self) -> None:
        cpu_started = time.process_time()
        try:
            data = load_sequence(self.layout, progress=lambda f: setattr(self, "progress", 0.8 * f))
            self.model = LabelModel(data, self.classes, self.voxel_size, self.min_instance_points)
            self.progress = 0.9
            full = self.model.view(0, len(self.layout.names) - 1)  # the page asks for this first
            self.model.view_payload(full)
            self.progress = 1.0
            self.load_s = time.perf_counter() - self.started
            self.load_cpu_s = time.process_time() - cpu_started
        except Exception as err:  # shown on the page and printed; the server stays up to say so
            self.error = f"{type(err).__name__}: {err}"
            traceback.print_exc()
        finally:
            self.ready.set()

    def start_loading(self) -> threading.Thread:
        thread = threading.Thread(target=self.load, name="salt-ui-load", daemon=True)
        thread.start()
        return thread


class SaltUiServer(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address: tuple[str, int], state: AppState) -> None:
        self.state = state
        super().__init__(address, SaltUiHandler)

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        shown = f"[{host}]" if ":" in str(host) else str(host)
        return f"http://{shown}:{port}/"


class SaltUiHandler(BaseHTTPRequestHandler):
    server: SaltUiServer
    server_version = "salt-ui/0.1"
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:
        pass  # one line per request would drown the URL and the errors

    # ------------------------------------------------------------ plumbing
    def _send(self, status: HTTPStatus, body: bytes, content_type: str,
              headers: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Content-Security-Policy", "default-src 'self'; style-src 'self' 'unsafe-inline'")
        for key, value in (headers or {}).items():
            self.send_header(key, value)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, status: HTTPStatus, payload: Any) -> None:
        self._send(status, json.dumps(payload).encode(), "application/json")

    def _error(self, status: HTTPStatus, message: str) -> None:
        self._json(status, {"error": message, "status": int(status)})

    def _check_host(self) -> None:
        host = self.headers.get("Host", "")
        bound = str(self.server.server_address[0])
        name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
        if bound in LOOPBACK_NAMES and name not in LOOPBACK_NAMES:
            raise RequestError(HTTPStatus.FORBIDDEN, f"Host {host!r} is not this loopback server")

    def _model(self) -> LabelModel:
        state = self.server.state
        if state.error:
            raise RequestError(HTTPStatus.INTERNAL_SERVER_ERROR, f"loading failed: {state.error}")
        if state.model is None:
            raise RequestError(HTTPStatus.SERVICE_UNAVAILABLE, "still loading the sequence")
        return state.model

    def _body(self) -> dict[str, Any]:
        content_type = self.headers.get("Content-Type", "").split(";")[0].strip().lower()
        if content_type != "application/json":
            raise RequestError(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "POST bodies must be application/json")
        try:
            length = int(self.headers.get("Content-Length", ""))
        except ValueError as err:
            raise RequestError(HTTPStatus.LENGTH_REQUIRED, "Content-Length is required") from err
        if length < 0 or length > MAX_BODY_BYTES:
            raise RequestError(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"body over {MAX_BODY_BYTES} bytes")
        raw = self.rfile.read(length)
        try:
            body = json.loads(raw or b"{}")
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise RequestError(HTTPStatus.BAD_REQUEST, f"malformed JSON: {err}") from err
        if not isinstance(body, dict):
            raise RequestError(HTTPStatus.BAD_REQUEST, "the JSON body must be an object")
        return body

    def _window(self, model: LabelModel, source: dict[str, Any]) -> tuple[int, int]:
        view = source.get("view", [0, len(model.names) - 1])
        if not isinstance(view, list) or len(view) != 2:
            raise RequestError(HTTPStatus.BAD_REQUEST, "view must be [start_frame, end_frame]")
        return model.check_window(view[0], view[1])

    def _query_window(self, model: LabelModel, query: dict[str, list[str]]) -> tuple[int, int]:
        try:
            start = int(query.get("start", ["0"])[0])
            end = int(query.get("end", [str(len(model.names) - 1)])[0])
        except ValueError as err:
            raise RequestError(HTTPStatus.BAD_REQUEST, "start and end must be integers") from err
        return model.check_window(start, end)

    def _dispatch(self, method: str) -> None:
        began = time.perf_counter()
        try:
            self._check_host()
            parts = urlsplit(self.path)
            path = parts.path
            if method == "GET":
                self._get(path, parse_qs(parts.query), began)
            else:
                self._post(path, began)
        except RequestError as err:
            self._error(err.status, err.message)
        except EditError as err:
            self._error(HTTPStatus.BAD_REQUEST, str(err))
        except (BrokenPipeError, ConnectionResetError):
            pass
        except Exception as err:  # a bug: say so in JSON rather than dropping the connection
            traceback.print_exc()
            self._error(HTTPStatus.INTERNAL_SERVER_ERROR, f"{type(err).__name__}: {err}")

    def do_GET(self) -> None:
        self._dispatch("GET")

    def do_HEAD(self) -> None:
        self._dispatch("GET")

    def do_POST(self) -> None:
        self._dispatch("POST")

    def _method_not_allowed(self) -> None:
        self._error(HTTPStatus.METHOD_NOT_ALLOWED, f"{self.command} is not allowed here")

    do_PUT = do_DELETE = do_PATCH = _method_not_allowed

    # ------------------------------------------------------------ routes
    def _static(self, relative: str) -> None:
        relative = unquote(relative)
        if "\x00" in relative or "\\" in relative:
            raise RequestError(HTTPStatus.BAD_REQUEST, "bad path")
        root = STATIC_DIR.resolve()
        target = (root / relative.lstrip("/")).resolve()
        if target != root and root not in target.parents:
            raise RequestError(HTTPStatus.FORBIDDEN, "path outside the served folder")
        if not target.is_file():
            if relative in ("", "index.html"):
                self._send(HTTPStatus.OK, NOT_BUILT_PAGE, "text/html; charset=utf-8")
                return
            raise RequestError(HTTPStatus.NOT_FOUND, f"no file {relative!r}")
        content_type = mimetypes.guess_type(target.name)[0] or "application/octet-stream"
        if content_type.startswith("text/") or content_type.endswith("javascript"):
            content_type += "; charset=utf-8"
        self._send(HTTPStatus.OK, target.read_bytes(), content_type)

    def _get(self, path: str, query: dict[str, list[str]], began: float) -> None:
        if path in ("/", "/index.html"):
            self._static("index.html")
        elif path.startswith("/static/"):
            self._static(path[len("/static/"):])
        elif path == "/api/info":
            self._json(HTTPStatus.OK, self._info())
        elif path == "/api/classes":
            model = self._model()
            self._json(HTTPStatus.OK, {"classes": model.class_list(), "palette": model.palette.tolist()})
        elif path in ("/api/view", "/api/labels"):
            model = self._model()
            start, end = self._query_window(model, query)
            view = model.view(start, end)
            with model.lock:
                body = model.view_payload(view) if path == "/api/view" else model.view_labels(view)
                version = model.version
            self._send(HTTPStatus.OK, body, "application/octet-stream", {
                "X-Salt-Points": str(view.size), "X-Salt-Window": f"{start},{end}",
                "X-Salt-Version": str(version),
                "X-Salt-Server-Ms": f"{(time.perf_counter() - began) * 1000:.1f}",
                "X-Salt-View-Build-Ms": f"{view.build_s * 1000:.1f}"})
        else:
            raise RequestError(HTTPStatus.NOT_FOUND, f"no such endpoint {path!r}")

    def _info(self) -> dict[str, Any]:
        state = self.server.state
        layout = state.layout
        info: dict[str, Any] = {
            "status": "error" if state.error else ("ready" if state.model is not None else "loading"),
            "error": state.error, "progress": round(state.progress, 3),
            "sequence": str(layout.directory), "frames": len(layout.names), "names": layout.names,
            "points": layout.num_points, "presegment_source": layout.presegment_source,
            "voxel_size": state.voxel_size, "min_instance_points": state.min_instance_points,
            "load_seconds": None if state.load_s is None else round(state.load_s, 3),
            "load_cpu_seconds": None if state.load_cpu_s is None else round(state.load_cpu_s, 3),
        }
        if state.model is not None:
            info.update(state.model.status())
        return info

    def _post(self, path: str, began: float) -> None:
        routes = {"/api/assign", "/api/lasso", "/api/split", "/api/merge", "/api/auto_instance",
                  "/api/undo", "/api/redo", "/api/save", "/api/classes"}
        if path not in routes:
            raise RequestError(HTTPStatus.NOT_FOUND, f"no such endpoint {path!r}")
        body = self._body()
        model = self._model()
        hidden = body.get("hidden", [])
        if path == "/api/assign":
            result = model.assign(model.view(*self._window(model, body)), body.get("point"), body.get("class"))
        elif path == "/api/lasso":
            result = model.lasso(model.view(*self._window(model, body)), body.get("points"),
                                 body.get("class"), hidden)
        elif path == "/api/split":
            result = model.split(model.view(*self._window(model, body)), body.get("points"), hidden)
        elif path == "/api/merge":
            result = model.merge(model.view(*self._window(model, body)), body.get("points"))
        elif path == "/api/auto_instance":
            result = model.auto_instance(body.get("min_points"))
        elif path == "/api/undo":
            result = model.undo()
        elif path == "/api/redo":
            result = model.redo()
        elif path == "/api/save":
            folder = body.get("folder", "labels")
            _refuse_a_file_as_folder(model.directory, folder)
            result = model.save(folder)
        else:
            result = {"class": model.add_user_class(body).to_json(), "classes": model.class_list(),
                      "palette": model.palette.tolist()}
        result.update(model.status())
        result["server_ms"] = round((time.perf_counter() - began) * 1000, 1)
        self._json(HTTPStatus.OK, result)


def _refuse_a_file_as_folder(directory: Path, folder: object) -> None:
    """A save into a path that is (or runs through) an existing file is the client's mistake: 409, not
    the 500 that mkdir's FileExistsError gave."""
    if not isinstance(folder, str) or not folder or "\x00" in folder or Path(folder).is_absolute() \
            or directory.resolve() not in (directory / folder).resolve().parents:
        return  # the model refuses it with its own message (and nothing outside the sequence is probed)
    target = directory
    for part in Path(folder).parts:
        target = target / part
        if target.exists() and not target.is_dir():
            raise RequestError(HTTPStatus.CONFLICT, f"cannot save into {folder!r}: "
                               f"{target.relative_to(directory)} is a file, not a folder")
