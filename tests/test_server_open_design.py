"""The studio's "Open design file" answers a hostile file with the clear error the CLI gives, not "Internal error"."""

from __future__ import annotations

import pytest

from studio.design import GripperDesign


@pytest.mark.parametrize(("name", "content", "reason"), [
    ("inf.json", b'{"sensor_resolution_bits": Infinity}', "sensor_resolution_bits=inf is out of range"),
    ("deep.json", b"[" * 1000 + b"]" * 1000, "uploaded design"),
    ("deep.toml", b"a = " + b"[" * 1000 + b"]" * 1000, "nested too deeply"),
    ("big.json", b'{"sensor_resolution_bits": ' + b"9" * 400 + b"}", "is out of range"),
])
def test_a_hostile_design_file_shows_the_clear_error_and_keeps_the_design(app, client, name, content, reason):
    tab = app.wait_for_tabs(1)[0]
    tab.worker.wait_idle()
    client.upload("Open design file", name, content)
    notes = client.wait_for(lambda: [m for m in client.find("NotificationShowMessage")
                                     if m["props"]["title"] in ("Could not do that", "Internal error in open")])
    assert notes[0]["props"]["title"] == "Could not do that"
    assert reason in notes[0]["props"]["body"] and len(notes[0]["props"]["body"]) < 400
    assert tab.session.design == GripperDesign()
