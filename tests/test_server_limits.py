"""What one client can make the server hold: uploads are refused while they arrive, frames are bounded."""

from __future__ import annotations

import tracemalloc
import uuid

import pytest
import trimesh

from studio.design import GripperDesign, design_to_text
from studio.server.app import StudioApp

PART = 512 * 1024  # what the browser sends per message


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    a = StudioApp(port=0, designs_dir=tmp_path_factory.mktemp("designs"), settle_s=0.15)
    yield a
    a.stop()


def _tab(app, client):
    client.gui("Upload object mesh")
    tab = next(t for t in app.wait_for_tabs(1) if t.client.client_id == max(app.tabs))
    tab.worker.wait_idle()
    return tab


def _notes(client, title: str, text: str = "") -> list:
    return [m for m in client.find("NotificationShowMessage")
            if m["props"]["title"] == title and text in m["props"]["body"]]


def _start(client, label: str, name: str, size_bytes: int, part_count: int) -> str:
    tid = str(uuid.uuid4())
    client.send({"type": "FileTransferStartUpload", "source_component_uuid": client.gui(label)["uuid"],
                 "transfer_uuid": tid, "filename": name, "mime_type": "", "part_count": part_count,
                 "size_bytes": size_bytes})
    return tid


def _part(client, label: str, tid: str, index: int, content: bytes) -> None:
    client.send({"type": "FileTransferPart", "source_component_uuid": client.gui(label)["uuid"],
                 "transfer_uuid": tid, "part_index": index, "content": content})


def _open_design(client) -> None:
    """A small upload after the others: once it is handled, every earlier message was too."""
    before = len(_notes(client, "Design opened"))
    client.upload("Open design file", "mine.toml", design_to_text(GripperDesign()).encode())
    client.wait_for(lambda: len(_notes(client, "Design opened")) > before)


def test_a_200_mb_upload_is_refused_when_it_starts_and_its_parts_are_not_kept(app, client):
    tab = _tab(app, client)
    chunk = b"\1" * PART
    tracemalloc.start()
    try:
        tid = _start(client, "Upload object mesh", "huge.stl", 200 * 1024 * 1024, 400)
        client.wait_for(lambda: _notes(client, "Upload refused", "huge.stl: 200.0 MB is over the 25 MB limit"))
        for i in range(120):  # 60 MB of parts after the refusal
            _part(client, "Upload object mesh", tid, i, chunk)
        _open_design(client)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert tab.uploads.in_flight_bytes() == 0
    assert tid not in tab.client.gui._current_file_upload_states
    assert peak < 30 * 1024 * 1024, f"{peak / 1e6:.0f} MB traced while 60 MB of a refused upload arrived"


def test_parts_adding_up_to_more_than_announced_are_refused_and_dropped(app, client):
    tab = _tab(app, client)
    tid = _start(client, "Upload object mesh", "liar.stl", 1000, 100)
    for i in range(4):
        _part(client, "Upload object mesh", tid, i, b"\2" * PART)
    client.wait_for(lambda: _notes(client, "Upload refused", "more than the 1,000 bytes it announced"))
    _open_design(client)
    assert tab.uploads.in_flight_bytes() == 0


def test_a_design_file_over_1_mb_is_refused_before_its_parts_arrive(app, client):
    _tab(app, client)
    _start(client, "Open design file", "big.toml", 3 * 1024 * 1024, 6)
    client.wait_for(lambda: _notes(client, "Upload refused", "big.toml: 3.0 MB is over the 1 MB limit"))


def test_the_upload_button_does_not_keep_the_file_it_imported(app, client):
    tab = _tab(app, client)
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.03).export(file_type="stl")
    client.upload("Upload object mesh", "ball.stl", ball)
    client.wait_for(lambda: _notes(client, "Imported ball.stl"))
    assert tab.sim.object_upload.value.content == b""


def test_a_message_over_the_frame_limit_closes_the_connection(app, client):
    _tab(app, client)
    tid = _start(client, "Upload object mesh", "frame.stl", 3 * 1024 * 1024, 1)
    _part(client, "Upload object mesh", tid, 0, b"\3" * (3 * 1024 * 1024))
    client.wait_for(lambda: client.ws.close_code is not None)
    assert client.ws.close_code == 1009  # message too big
