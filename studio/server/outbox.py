"""Outbox: one client's messages that viser has queued and not yet taken to send, and a stuck client.

viser 1.1.1 queues a client's outgoing messages in an unbounded buffer (later updates of the same
node or value replace earlier ones, but notifications and new nodes add up), and its sender waits
for the socket when the client does not read. Two bounds sit on that:

- a tab does not start its next rebuild while its previous frame still waits in the buffer
  (`wait_sent`), so a tab has at most one frame queued beyond what the socket holds, and its
  edits coalesce meanwhile (latest wins);
- a client whose oldest queued message has not been taken for `stuck_s` is not reading: its
  connection is closed (`StudioApp`'s watchdog), which frees its buffer and its tab.
"""

from __future__ import annotations

import asyncio
import time

import viser

#: A client whose oldest queued message waited this long is disconnected (a browser tab in the
#: background still reads its socket; only a stalled or hostile client does not).
STUCK_S = 30.0


class Outbox:
    """The outgoing buffer of one client.

    Args:
        client: the tab's client handle.
    """

    def __init__(self, client: viser.ClientHandle) -> None:
        self._buffer = client._websock_connection.get_message_buffer()
        self._oldest: int | None = None
        self._oldest_since = time.monotonic()

    def pending(self) -> int:
        """Messages queued and not yet taken to send."""
        return len(self._buffer.message_from_id)

    def wait_sent(self, timeout_s: float = STUCK_S) -> bool:
        """Block until every queued message was taken to send (or the client left); False on timeout."""
        deadline = time.monotonic() + timeout_s
        while self._buffer.message_from_id and not self._buffer.done:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.002)
        return True

    def stuck_s(self) -> float:
        """How long the oldest queued message has waited, as seen by successive calls (0: none waits)."""
        try:
            oldest = next(iter(self._buffer.message_from_id), None)
        except RuntimeError:  # the sender changed the buffer just then: it is not stuck
            oldest = None
        now = time.monotonic()
        if oldest is None or oldest != self._oldest:
            self._oldest, self._oldest_since = oldest, now
            return 0.0
        return now - self._oldest_since


def disconnect(server: viser.ViserServer, client_id: int, reason: str) -> None:
    """Close one client's websocket (viser 1.1.1 has no per-client close)."""
    websock = server._websock_server
    connection = websock._live_connections.get(client_id)
    loop = websock._background_event_loop
    if connection is not None and loop is not None:
        asyncio.run_coroutine_threadsafe(connection.close(1008, reason[:120]), loop)
