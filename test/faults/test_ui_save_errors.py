"""`salt ui`: a save request naming an existing file (not a folder) is the client's mistake, answered
with a 4xx that says so, not a 500 (issue 19, item 8)."""

from __future__ import annotations

import http.client
import json
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ui"))  # the synthetic run of the UI tests
from synthetic_run import make_run

from salt_ui.classes import semantic_kitti_classes
from salt_ui.sequence import inspect_sequence
from salt_ui.server import AppState, SaltUiServer

pytestmark = pytest.mark.faults


@pytest.fixture
def server(tmp_path: Path) -> Iterator[SaltUiServer]:
    make_run(tmp_path / "run")
    state = AppState(inspect_sequence(tmp_path / "run"), semantic_kitti_classes(), 0.15, 30)
    state.load()
    instance = SaltUiServer(("127.0.0.1", 0), state)
    thread = threading.Thread(target=instance.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    yield instance
    instance.shutdown()
    instance.server_close()


def save(server: SaltUiServer, folder: str) -> tuple[int, dict]:
    connection = http.client.HTTPConnection("127.0.0.1", server.server_address[1], timeout=30)
    connection.request("POST", "/api/save", body=json.dumps({"folder": folder}).encode(),
                       headers={"Content-Type": "application/json"})
    response = connection.getresponse()
    body = json.loads(response.read())
    connection.close()
    return response.status, body


@pytest.mark.parametrize("folder", ["poses.txt", "poses.txt/labels", "labels/000000.label"])
def test_a_save_naming_an_existing_file_is_a_4xx(server, folder):
    sequence = server.state.layout.directory
    before = {p: p.read_bytes() for p in sequence.rglob("*") if p.is_file()}
    status, body = save(server, folder)
    assert 400 <= status < 500, body
    assert "not a folder" in body["error"] and folder.split("/")[0] in body["error"]
    assert {p: p.read_bytes() for p in sequence.rglob("*") if p.is_file()} == before
    status, _ = save(server, "labels")  # the server goes on working
    assert status == 200


@pytest.mark.parametrize("folder", ["/etc/passwd", "../../../run.json", "a\x00b", ""])
def test_a_save_outside_the_sequence_stays_a_400(server, folder):
    status, body = save(server, folder)
    assert status == 400, body
