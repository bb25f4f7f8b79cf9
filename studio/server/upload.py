"""Upload limits of one tab: a file over its button's limit is refused while its parts arrive.

viser 1.1.1 keeps every part of a transfer in memory until the last one arrives and only then
calls the button's callback, so a limit checked there comes after the whole file is held (and
the button keeps the file as its value afterwards). The guard hooks viser's own transfer
messages on the tab's connection instead: when a transfer starts it checks the declared size
against the button's limit and the bytes this tab has in flight, and while parts arrive it checks
that they do not add up to more than declared. A refused transfer's buffered parts are dropped
at once and its later parts are ignored by viser (its transfer is no longer known). Every frame
is at most `CONNECTION_LIMITS["max_size"]` (studio.server.access), so a tab never holds more than
its limit plus one frame of an upload.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import viser
from viser import _messages

Refusal = Callable[[str, str], None]
MB = 1024 * 1024  # the sizes a file browser shows


class UploadGuard:
    """Refuses the uploads of one client's upload buttons that are over their limits.

    Args:
        client: the tab's client; its upload buttons are client-scoped.
        on_refused: called with the file name and the reason (on viser's event loop: keep it short).
    """

    def __init__(self, client: viser.ClientHandle, on_refused: Refusal) -> None:
        self._client = client
        self._on_refused = on_refused
        self._limits: dict[str, int] = {}
        connection = client._websock_connection  # viser's per-client message dispatch
        connection.register_handler(_messages.FileTransferStartUpload, self._on_start)
        connection.register_handler(_messages.FileTransferPart, self._on_part)

    def limit(self, button: viser.GuiUploadButtonHandle, max_bytes: int) -> None:
        """Refuse files over `max_bytes` on this button."""
        self._limits[button._impl.uuid] = max_bytes

    def in_flight_bytes(self) -> int:
        """Bytes of this tab's unfinished uploads held by viser."""
        return sum(sum(len(p) for p in s["parts"].values()) for s in self._transfers().values())

    @staticmethod
    def release(button: viser.GuiUploadButtonHandle) -> viser.UploadedFile:
        """The button's file, taken off the button so it is not kept after it was handled."""
        upload = button.value
        button._impl.value = viser.UploadedFile("", b"")
        return upload

    def _transfers(self) -> dict[str, Any]:
        return self._client.gui._current_file_upload_states

    def _on_start(self, _client_id: int, message: _messages.FileTransferStartUpload) -> None:
        transfers = self._transfers()
        if message.transfer_uuid not in transfers:
            return
        limit = self._limits.get(message.source_component_uuid, max(self._limits.values(), default=0))
        declared = sum(s["total_bytes"] for s in transfers.values())
        if message.size_bytes > limit:
            self._refuse(message.transfer_uuid, message.filename,
                         f"{message.size_bytes / MB:.1f} MB is over the {limit / MB:.0f} MB limit")
        elif declared > max(self._limits.values(), default=0):
            self._refuse(message.transfer_uuid, message.filename,
                         f"the uploads in progress in this tab would add up to {declared / MB:.1f} MB; "
                         "wait until they finish")

    def _on_part(self, _client_id: int, message: _messages.FileTransferPart) -> None:
        state = self._transfers().get(message.transfer_uuid)
        if state is not None and state["transferred_bytes"] > state["total_bytes"]:
            self._refuse(message.transfer_uuid, state["filename"],
                         f"the browser sent more than the {state['total_bytes']:,} bytes it announced")

    def _refuse(self, transfer_uuid: str, filename: str, reason: str) -> None:
        self._transfers().pop(transfer_uuid, None)
        self._on_refused(filename, reason)
