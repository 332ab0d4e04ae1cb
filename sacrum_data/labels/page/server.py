"""The labelling page's HTTP server: static files, the JSON API (`api`) and frames, guarded by a token.

Every request carries the token (`?token=` on GETs, the `X-Token` header on the POST). A save names
the dataset version the page read; if the dataset moved on since (another tab, a re-ingest), the save
is refused with HTTP 409 and nothing is written. With a predictions table (`PageConfig.suggest`) the
page also shows the model's suggestions.
"""

from __future__ import annotations

import html
import json
import logging
import secrets
import threading
import urllib.parse
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from sacrum_data.dataset import Dataset, open_dataset
from sacrum_data.errors import PageError, SacrumDataError
from sacrum_data.labels.page.api import ApiError, save_labels, subject_payload, subjects_payload
from sacrum_data.labels.records import default_annotator
from sacrum_data.labels.suggestions import Suggestions, read_suggestions

logger = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).parent / "static"
_STATIC_TYPES = {
    "index.html": "text/html; charset=utf-8",
    "app.js": "text/javascript; charset=utf-8",
    "app.css": "text/css; charset=utf-8",
}
_MAX_BODY_BYTES = 1 << 20
MAX_JSON_DEPTH = 32
"""A save nests 3 levels ({"sacrum_bins": [[row, col]]}); deeper bodies are refused before use."""


@dataclass(frozen=True)
class PageConfig:
    """How the labelling page is served."""

    host: str = "127.0.0.1"
    """The address to listen on (127.0.0.1: this machine only)."""
    port: int = 0
    """The port; 0 picks a free one."""
    annotator: str | None = None
    """Who labels; default: the login name. The page may name another."""
    thumb_height: int = 96
    """Thumbnail height, pixels (the width keeps the frame's aspect ratio)."""
    idle_timeout_s: float = 30.0
    """A connection that sends nothing for this long (no request, or a body that stops) is closed."""
    suggest: Path | None = None
    """A predictions table of `sacrum-train predict`, or its run folder: the model's suggestions."""


class LabelServer(ThreadingHTTPServer):
    """The server of one dataset; `url` is the page's address, token included."""

    daemon_threads = True

    def __init__(self, root: Path | str, config: PageConfig = PageConfig()) -> None:
        """Check that `root` is a dataset (and the suggestions fit it), then bind (not yet serving: call
        `serve_forever`).

        Raises:
            DatasetFormatError: no dataset at `root`.
            LabelError: suggestions that cannot be read or do not fit the dataset.
            PageError: the address cannot be bound.
        """
        self.root = Path(root)
        self.config = config
        self.token = secrets.token_urlsafe(16)
        self.annotator = config.annotator or default_annotator()
        self.write_lock = threading.Lock()
        self._cache_lock = threading.Lock()
        self._cached: tuple[tuple[int, int], Dataset] | None = None
        self._frames: dict[tuple[str, str], npt.NDArray[np.uint8]] = {}
        dataset = open_dataset(self.root)
        self.suggestions: Suggestions | None = (
            None if config.suggest is None else read_suggestions(config.suggest, dataset)
        )
        try:
            super().__init__((config.host, config.port), _Handler)
        except OSError as exc:
            raise PageError(
                f"Cannot serve the labelling page on {config.host}:{config.port}: {exc.strerror or exc}. "
                "Pass another --port (0 picks a free one) or --host."
            ) from exc

    @property
    def url(self) -> str:
        """http://host:port/?token=..."""
        host, port = str(self.server_address[0]), int(self.server_address[1])
        shown = f"[{host}]" if ":" in host else host
        return f"http://{shown}:{port}/?token={self.token}"

    def dataset(self) -> Dataset:
        """The dataset as it is now; reopened only when dataset.json was replaced."""
        stat = (self.root / "dataset.json").stat()
        key = (stat.st_ino, stat.st_mtime_ns)
        with self._cache_lock:
            if self._cached is None or self._cached[0] != key:
                self._cached = (key, open_dataset(self.root))
                self._frames.clear()
            return self._cached[1]

    def frames(self, dataset: Dataset, subject_id: str) -> npt.NDArray[np.uint8]:
        """One subject's frames (memory-mapped, kept while the version stays)."""
        key = (dataset.version, subject_id)
        with self._cache_lock:
            if key not in self._frames:
                self._frames[key] = dataset.load_frames(subject_id)
            return self._frames[key]


def start_server(root: Path | str, config: PageConfig = PageConfig()) -> tuple[LabelServer, threading.Thread]:
    """A server for `root`, serving in a daemon thread (stop it with `server.shutdown()`)."""
    server = LabelServer(root, config)
    thread = threading.Thread(target=server.serve_forever, name="labelui", daemon=True)
    thread.start()
    return server, thread


def thumbnail_png(server: LabelServer, parts: list[str], full: bool = False) -> bytes:
    """GET /api/frame/<id>/<row>/<col>/<slot>.png: one frame, resized to the thumbnail height (`?full=1`:
    at its stored size, for the page's large view)."""
    import cv2

    if len(parts) != 4 or not parts[3].endswith(".png"):
        raise ApiError(HTTPStatus.NOT_FOUND, "Frames are at /api/frame/<subject>/<row>/<col>/<slot>.png.")
    dataset = server.dataset()
    subject_id = parts[0]
    if subject_id not in dataset.subject_ids:
        raise ApiError(HTTPStatus.NOT_FOUND, f"No subject '{subject_id}' in '{dataset.root}'.")
    try:
        row, col, slot = int(parts[1]), int(parts[2]), int(parts[3][: -len(".png")])
    except ValueError as exc:
        raise ApiError(HTTPStatus.NOT_FOUND, "row, col and slot must be integers.") from exc
    shape = dataset.grid_shape
    if not (0 <= row < shape.rows and 0 <= col < shape.cols and 0 <= slot < shape.frames_per_bin):
        raise ApiError(HTTPStatus.NOT_FOUND, f"No frame {row},{col},{slot} in the {shape} grid.")
    frame = np.ascontiguousarray(server.frames(dataset, subject_id)[row, col, slot])
    height = server.config.thumb_height
    if not full and frame.shape[0] > height:
        width = max(1, round(frame.shape[1] * height / frame.shape[0]))
        frame = cv2.resize(frame, (width, height), interpolation=cv2.INTER_AREA)
    ok, encoded = cv2.imencode(".png", frame)
    if not ok:
        raise ApiError(HTTPStatus.INTERNAL_SERVER_ERROR, "Cannot encode the frame as PNG.")
    return bytes(encoded.tobytes())


def _json_depth(value: Any) -> int:
    """How deeply arrays and objects nest in a parsed JSON value (a scalar: 0)."""
    depth, stack = 0, [(value, 1)]
    while stack:
        item, level = stack.pop()
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else None
        if children is not None:
            depth = max(depth, level)
            stack.extend((child, level + 1) for child in children)
    return depth


def _parse_body(raw: bytes) -> Any:
    """The JSON of a request body, refused (400) when it is not JSON or nests too deeply."""
    too_deep = f"The body nests deeper than {MAX_JSON_DEPTH} levels."
    try:
        body = json.loads(raw)
    except RecursionError as exc:  # json's parser recurses: far deeper bodies stop it here
        raise ApiError(HTTPStatus.BAD_REQUEST, too_deep) from exc
    except ValueError as exc:
        raise ApiError(HTTPStatus.BAD_REQUEST, f"The body is not JSON: {exc}") from exc
    if _json_depth(body) > MAX_JSON_DEPTH:
        raise ApiError(HTTPStatus.BAD_REQUEST, too_deep)
    return body


class _Handler(BaseHTTPRequestHandler):
    server: LabelServer
    protocol_version = "HTTP/1.1"

    def setup(self) -> None:
        super().setup()
        self.connection.settimeout(self.server.config.idle_timeout_s)  # a read that waits longer: closed

    def _body_length(self) -> int:
        given = self.headers.get_all("Content-Length") or []
        text = given[0].strip() if len(given) == 1 else ""
        if not (text.isascii() and text.isdigit() and 0 < int(text) <= _MAX_BODY_BYTES):
            shown = ", ".join(repr(v[:20]) for v in given) or "none"
            raise ApiError(
                HTTPStatus.BAD_REQUEST,
                f"The body must be JSON of 1 byte to 1 MiB with one Content-Length (got {shown}).",
            )
        return int(text)

    def log_message(self, format: str, *args: Any) -> None:
        logger.debug("%s " + format, self.address_string(), *args)

    def _send(self, status: HTTPStatus, body: bytes, content_type: str, cache: str = "no-store") -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", cache)
        self.send_header("X-Content-Type-Options", "nosniff")
        try:
            self.end_headers()
            self.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError):  # the browser dropped a request it no longer needs
            self.close_connection = True
            logger.debug("%s left before the answer to %s", self.address_string(), self.path)

    def _send_json(self, status: HTTPStatus, payload: Any) -> None:
        self._send(status, json.dumps(payload).encode(), "application/json")

    def _check_token(self, given: str | None) -> None:
        if given is None or not secrets.compare_digest(given.encode(), self.server.token.encode()):
            raise ApiError(
                HTTPStatus.FORBIDDEN,
                "Wrong or missing token: open the address that sacrum-data label printed.",
            )

    def _handle(self, method: str) -> None:
        try:
            url = urllib.parse.urlsplit(self.path)
            if method == "POST":
                self._check_token(self.headers.get("X-Token"))
                self._post(url.path)
            else:
                query = urllib.parse.parse_qs(url.query)
                self._check_token(query.get("token", [None])[0])
                self._get(url.path, query.get("full", ["0"])[0] == "1")
        except ApiError as exc:
            self.close_connection = method == "POST"  # the body may be unread
            self._send_json(exc.status, {"error": str(exc)})
        except SacrumDataError as exc:
            self.close_connection = method == "POST"
            self._send_json(HTTPStatus.INTERNAL_SERVER_ERROR, {"error": str(exc)})

    def do_GET(self) -> None:
        self._handle("GET")

    def do_POST(self) -> None:
        self._handle("POST")

    def _get(self, path: str, full: bool) -> None:
        parts = [urllib.parse.unquote(p) for p in path.strip("/").split("/")]
        name = parts[0] or "index.html"
        if len(parts) == 1 and name in _STATIC_TYPES:
            data = (STATIC_DIR / name).read_text(encoding="utf-8")
            if name == "index.html":
                data = data.replace("__TOKEN__", html.escape(self.server.token))
            self._send(HTTPStatus.OK, data.encode(), _STATIC_TYPES[name])
        elif parts[:2] == ["api", "subjects"] and len(parts) == 2:
            self._send_json(HTTPStatus.OK, subjects_payload(self.server.dataset(), self.server.suggestions))
        elif parts[:2] == ["api", "subject"] and len(parts) == 3:
            payload = subject_payload(self.server.dataset(), parts[2], self.server.suggestions)
            self._send_json(HTTPStatus.OK, payload)
        elif parts[:2] == ["api", "frame"]:
            cache = "private, max-age=86400"  # the page adds the dataset version to the address
            self._send(HTTPStatus.OK, thumbnail_png(self.server, parts[2:], full), "image/png", cache)
        else:
            raise ApiError(HTTPStatus.NOT_FOUND, f"Nothing at {path}.")

    def _post(self, path: str) -> None:
        if path != "/api/labels":
            raise ApiError(HTTPStatus.NOT_FOUND, f"Nothing to post at {path}.")
        body = _parse_body(self.rfile.read(self._body_length()))
        self._send_json(HTTPStatus.OK, save_labels(self.server, body))
