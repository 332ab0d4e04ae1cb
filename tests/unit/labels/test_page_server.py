"""The labelling server against bad clients: a bad Content-Length, deeply nested JSON, a long annotator
name and idle sockets are refused or closed, never a traceback, and the server keeps serving."""

from __future__ import annotations

import http.client
import json
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from sacrum_data.dataset import open_dataset
from sacrum_data.labels.page import LabelServer, PageConfig, start_server
from sacrum_data.labels.page.api import MAX_ANNOTATOR_CHARS
from sacrum_data.labels.page.server import MAX_JSON_DEPTH

IDLE_S = 0.5


@pytest.fixture
def server(grids: Path) -> Iterator[LabelServer]:
    """The page's server on a free port, idle sockets closed after IDLE_S."""
    running, thread = start_server(grids, PageConfig(annotator="tester", idle_timeout_s=IDLE_S))
    yield running
    running.shutdown()
    running.server_close()
    thread.join(5)


def _connect(server: LabelServer) -> socket.socket:
    host, port = str(server.server_address[0]), int(server.server_address[1])
    return socket.create_connection((host, port), timeout=10)


def _post_head(server: LabelServer, *headers: str) -> bytes:
    lines = ["POST /api/labels HTTP/1.1", "Host: localhost", f"X-Token: {server.token}", *headers, "", ""]
    return "\r\n".join(lines).encode()


def _exchange(server: LabelServer, request: bytes) -> tuple[int, Any]:
    """Send raw bytes, read one response: (status, parsed JSON body)."""
    with _connect(server) as sock:
        sock.sendall(request)
        response = http.client.HTTPResponse(sock)
        response.begin()
        return response.status, json.loads(response.read())


def _post_json(server: LabelServer, body: Any) -> tuple[int, Any]:
    data = json.dumps(body).encode()
    return _exchange(server, _post_head(server, f"Content-Length: {len(data)}") + data)


def _still_serving(server: LabelServer) -> None:
    request = f"GET /api/subjects?token={server.token} HTTP/1.1\r\nHost: localhost\r\n\r\n".encode()
    status, payload = _exchange(server, request)
    assert status == 200
    assert [s["id"] for s in payload["subjects"]] == ["S01", "S02"]


@pytest.mark.parametrize(
    "headers",
    [
        (),
        ("Content-Length: -5",),
        ("Content-Length: abc",),
        ("Content-Length: 1e3",),
        ("Content-Length: 0",),
        (f"Content-Length: {(1 << 20) + 1}",),
        ("Content-Length: 2", "Content-Length: 3"),
    ],
    ids=["missing", "negative", "not a number", "exponent", "zero", "over 1 MiB", "twice"],
)
def test_a_bad_content_length_is_400(
    server: LabelServer, headers: tuple[str, ...], capsys: pytest.CaptureFixture[str]
) -> None:
    status, payload = _exchange(server, _post_head(server, *headers) + b"{}")
    assert status == 400
    assert payload["error"].startswith("The body must be JSON of 1 byte to 1 MiB with one Content-Length")
    _still_serving(server)
    assert "Traceback" not in capsys.readouterr().err


def _nested(depth: int) -> str:
    return "[" * depth + "]" * depth


@pytest.mark.parametrize("depth", [MAX_JSON_DEPTH + 1, 100_000])
def test_deeply_nested_json_is_400(
    server: LabelServer, depth: int, capsys: pytest.CaptureFixture[str]
) -> None:
    data = f'{{"subject": "S01", "sacrum_bins": {_nested(depth - 1)}}}'.encode()
    status, payload = _exchange(server, _post_head(server, f"Content-Length: {len(data)}") + data)
    assert status == 400
    assert payload == {"error": f"The body nests deeper than {MAX_JSON_DEPTH} levels."}
    _still_serving(server)
    assert "Traceback" not in capsys.readouterr().err


def test_json_as_deep_as_allowed_is_judged_as_a_save(server: LabelServer) -> None:
    status, payload = _post_json(server, json.loads(f'{{"sacrum_bins": {_nested(MAX_JSON_DEPTH - 1)}}}'))
    assert status == 400
    assert payload["error"].startswith("Cannot save: 'subject' must be a string")


def test_the_annotator_name_is_capped(server: LabelServer, grids: Path) -> None:
    base = open_dataset(grids).version
    save = {"subject": "S01", "base_version": base, "sacrum_bins": [[1, 1]]}
    status, payload = _post_json(server, {**save, "annotator": "a" * (MAX_ANNOTATOR_CHARS + 1)})
    assert (status, payload["error"]) == (
        400,
        f"Cannot save: 'annotator' must be at most {MAX_ANNOTATOR_CHARS} characters.",
    )
    status, payload = _post_json(server, {**save, "annotator": "tab\there"})
    assert (status, payload["error"]) == (400, "Cannot save: 'annotator' must hold no control characters.")
    longest = "b" * MAX_ANNOTATOR_CHARS
    status, payload = _post_json(server, {**save, "annotator": longest})
    assert status == 200, payload
    assert payload["annotator"] == longest
    bins = open_dataset(grids).bins
    assert set(bins[bins.subject_id == "S01"].label_annotator) == {longest}


def test_an_idle_socket_is_closed(server: LabelServer) -> None:
    with _connect(server) as sock:
        assert sock.recv(1024) == b""  # closed by the server after IDLE_S, with nothing sent
    _still_serving(server)


def test_a_body_that_stops_coming_is_closed(server: LabelServer, grids: Path) -> None:
    before = open_dataset(grids).version
    with _connect(server) as sock:
        sock.sendall(_post_head(server, "Content-Length: 100") + b'{"subject": ')
        assert sock.recv(1024) == b""
    _still_serving(server)
    assert open_dataset(grids).version == before
