"""Tabs take turns: the least recently served tab goes first, and a client that never reads is dropped."""

from __future__ import annotations

import threading

import msgspec.msgpack
import viser
import websockets.sync.client
from viser_client import CAMERA, WAIT_S, HeadlessClient

from cad.part import clear_cache
from studio.design import FIELD_SPECS
from studio.server.app import StudioApp
from studio.server.panels import panel_label
from studio.server.worker import FairGate, SessionWorker


def _until(pred, timeout: float = WAIT_S) -> None:
    done = threading.Event()
    deadline = threading.Timer(timeout, done.set)
    deadline.start()
    try:
        while not pred():
            assert not done.wait(0.005), "condition not met within the timeout"
    finally:
        deadline.cancel()


def test_the_gate_serves_the_tab_that_waited_longest_since_its_last_turn_first():
    gate = FairGate(slots=1)
    with gate.turn(2):  # tab 2 was just served
        pass
    release, order = threading.Event(), []

    def hold() -> None:
        with gate.turn(1):
            release.wait(WAIT_S)

    def take(owner: int) -> None:
        with gate.turn(owner):
            order.append(owner)

    holder = threading.Thread(target=hold)
    holder.start()
    _until(lambda: gate._free == 0)
    waiters = [threading.Thread(target=take, args=(owner,)) for owner in (2, 3)]  # 2 asks first
    for w in waiters:
        w.start()
        _until(lambda w=w: len(gate._waiting) == waiters.index(w) + 1)
    release.set()
    for t in (holder, *waiters):
        t.join(WAIT_S)
    assert order == [3, 2]  # tab 3 was never served: it goes before tab 2, which asked first


def test_the_gate_is_contended_while_a_tab_waits_for_a_turn():
    gate = FairGate(slots=1)
    assert not gate.contended()
    holding, release = threading.Event(), threading.Event()

    def hold() -> None:
        with gate.turn(1):
            holding.set()
            release.wait(WAIT_S)

    holder = threading.Thread(target=hold)
    holder.start()
    holding.wait(WAIT_S)
    assert not gate.contended()  # one tab runs, nobody waits
    waiter = threading.Thread(target=lambda: gate.turn(2).__enter__())
    waiter.start()
    _until(gate.contended)
    release.set()
    holder.join(WAIT_S)
    waiter.join(WAIT_S)
    assert not gate.contended()


def test_a_job_due_later_runs_once_with_the_last_function_submitted_under_its_key():
    ran: list[str] = []
    worker = SessionWorker("test", lambda key, exc: ran.append(f"error {exc}"))
    try:
        worker.submit_after("settle", lambda: ran.append("first"), 0.05)
        worker.submit_after("settle", lambda: ran.append("second"), 0.05)
        _until(lambda: ran)
        worker.submit("other", lambda: ran.append("other"))
        assert worker.wait_idle()
        assert ran == ["second", "other"]
    finally:
        worker.close()


def test_gated_jobs_take_a_turn_and_others_do_not():
    gate = FairGate(slots=1)
    seen: list[tuple[str, int]] = []
    worker = SessionWorker("test", lambda key, exc: None, gate, gated=("edit",))
    try:
        worker.submit("edit", lambda: seen.append(("edit", gate._free)))
        worker.submit("simulate", lambda: seen.append(("simulate", gate._free)))
        assert worker.wait_idle()
        assert seen == [("edit", 0), ("simulate", 1)]
    finally:
        worker.close()


def test_a_client_that_never_reads_its_socket_is_disconnected(tmp_path):
    app = StudioApp(port=0, designs_dir=tmp_path, stuck_s=1.0)
    watcher = HeadlessClient(app.port, token=app.token)  # a reading tab, which must stay
    try:
        uri = f"ws://127.0.0.1:{app.port}/?token={app.token}"
        # max_queue=1: the client library stops reading the socket after one frame it was not asked for
        with websockets.sync.client.connect(uri, subprotocols=[f"viser-v{viser.__version__}"], max_queue=1,
                                            max_size=None) as silent:
            silent.send(msgspec.msgpack.encode(CAMERA))
            tabs = app.wait_for_tabs(2)
            tab = max(tabs, key=lambda t: t.client.client_id)
            value = [45.0]

            def flood() -> bool:  # new meshes for the silent client until the server gives up on it
                if tab.client.client_id not in app.tabs:
                    return True
                value[0] = 90.0 if value[0] < 60 else 45.0
                tab.fields["proximal_length_mm"].value = value[0]
                return False

            _until(flood, timeout=2 * WAIT_S)
        assert len(app.tabs) == 1 and watcher.gui(panel_label(FIELD_SPECS["proximal_length_mm"]))
    finally:
        watcher.close()
        app.stop()


def test_an_edit_during_a_settle_goes_first_and_the_settle_starts_over(app, client):
    """The settle builds one print part per turn: an edit that arrives meanwhile waits one step, not a
    whole print rebuild and readout, and the settle that follows it ends on the edit's value."""
    tab = app.wait_for_tabs(1)[0]
    label = panel_label(FIELD_SPECS["proximal_length_mm"])
    tab.worker.wait_idle()
    in_part, release = threading.Event(), threading.Event()
    build_next = tab.session.build_next_part
    held: list[str | None] = []

    def slow_first_part(resolution: str) -> str | None:
        name = build_next(resolution)
        if not held:  # the first print part of the first settle: hold it until the edit has arrived
            held.append(name)
            in_part.set()
            release.wait(WAIT_S)
        return name

    tab.session.build_next_part = slow_first_part  # type: ignore[method-assign]
    settles, yielded, applied = tab.stats.settles, tab.stats.settles_yielded, tab.stats.edits_applied
    clear_cache()  # another test may have built these print parts already
    client.set_value(label, 61.3)
    assert in_part.wait(WAIT_S), "the settle did not start"
    assert held[0] is not None  # it really was building a part
    client.set_value(label, 62.3)
    _until(lambda: tab._edit_waiting())  # the second edit waits behind the held step
    release.set()
    _until(lambda: tab.stats.settled_design is not None and tab.stats.settled_design.proximal_length_mm == 62.3)
    assert tab.stats.settles_yielded == yielded + 1  # the first settle gave way after its one step
    assert tab.stats.settles == settles + 1  # and only the settle after the last edit ran to its end
    assert tab.stats.edits_applied == applied + 2


def test_a_new_tab_builds_its_first_meshes_and_readout_one_turn_of_the_gate_per_step(tmp_path, monkeypatch):
    """A tab that connects while others drag holds them up by one part at a time, not by all six print
    parts and the readout in one turn."""
    turns: list[int] = []
    turn = FairGate.turn

    def counted(self: FairGate, owner: int):
        turns.append(owner)
        return turn(self, owner)

    monkeypatch.setattr(FairGate, "turn", counted)
    clear_cache()  # every print part is a real build
    app = StudioApp(port=0, designs_dir=tmp_path / "designs")
    client = HeadlessClient(app.port, token=app.token)
    try:
        tab = app.wait_for_tabs(1)[0]
        _until(lambda: tab.stats.settles >= 1)
        tab.worker.wait_idle()
        assert tab.stats.print_rebuilds == 1 and "PLA" in tab.readout.content
        # six print parts (finger parts once), the layout, the meshes, the derived figures, the print checks
        assert turns.count(id(tab.worker)) >= 10
    finally:
        client.close()
        app.stop()
