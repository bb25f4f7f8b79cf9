"""HeadlessClient: an in-process websocket client speaking viser 1.1.1's wire protocol (tests, bench).

The protocol is internal to viser and version-coupled; this helper is pinned to viser 1.1.x.
"""

from __future__ import annotations

import asyncio
import re
import threading
import time
import uuid
from collections.abc import Callable
from typing import Any

import msgspec.msgpack
import numpy as np
import viser
import websockets
import zstandard

CAMERA = dict(type="ViewerCameraMessage", wxyz=(1.0, 0.0, 0.0, 0.0), position=(0.3, -0.3, 0.3), fov=1.0,
              near=0.01, far=100.0, image_height=720, image_width=1280, look_at=(0.0, 0.0, 0.0),
              up_direction=(0.0, 0.0, 1.0))


def decode_server_frame(raw: bytes) -> list[dict[str, Any]]:
    """The messages of one server frame, numpy arrays resolved."""
    inner_len = int.from_bytes(raw[0:8], "little")
    comp_len = int.from_bytes(raw[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(raw[16:16 + comp_len], max_output_size=inner_len)
    payload = msgspec.msgpack.decode(inner)
    offset, bufs = 16 + comp_len, []
    for n in payload["binaryBufferLengths"]:
        offset += (8 - offset % 8) % 8
        bufs.append(raw[offset:offset + n])
        offset += n

    def resolve(o: Any) -> Any:
        if isinstance(o, dict):
            if "__binary_index" in o and "dtype" in o:
                return np.frombuffer(bufs[o["__binary_index"]], dtype=np.dtype(o["dtype"]))
            return {k: resolve(v) for k, v in o.items()}
        if isinstance(o, list):
            return [resolve(v) for v in o]
        return o

    return [resolve(m) for m in payload["messages"]]


#: How long a wait may take before it fails: generous, since a wait ends as soon as its condition
#: holds, and a CI machine running the other pytest worker's physics beside this one is slow.
WAIT_S = 60.0


#: What the studio's tab-identity script does in a browser, replayed here: it copies the tab id kept in
#: sessionStorage into a localStorage key (studio/server/identity.py), or writes a new tab id.
_HANDOVER_JS = re.compile(r'localStorage\.setItem\("viser-user:" \+ "([^"]+)", id\)')
_WRITE_ID_JS = re.compile(r'sessionStorage\.setItem\("gripper-studio-tab", "([^"]+)"\)')


class HeadlessClient:
    """Connects like a browser tab, records every message with its arrival time, sends GUI events.

    Args:
        port: the server's port (on 127.0.0.1).
        tab_id: the id this "browser tab" keeps in its sessionStorage (None: a new tab, which gets
            one from the studio's script like a browser does); reconnect with the same id to act
            as a reload of that tab.
        token: sent as `?token=` in the websocket URL (the studio's access token).
        origin: the Origin header a browser would send (None: none, like a non-browser client).
        host_name: the name in the URL and so in the Host header (the socket still goes to 127.0.0.1).
        cookie: a Cookie header.
    """

    def __init__(self, port: int, timeout: float = WAIT_S, tab_id: str | None = None, *, token: str | None = None,
                 origin: str | None = None, host_name: str = "127.0.0.1", cookie: str | None = None) -> None:
        self.port = port
        self.tab_id = tab_id
        self.local_storage: dict[str, str] = {}
        self._uri = f"ws://{host_name}:{port}/" + (f"?token={token}" if token else "")
        self._origin = origin
        self._headers = {"Cookie": cookie} if cookie else None
        self.messages: list[dict[str, Any]] = []
        self.arrivals: list[float] = []
        self._lock = threading.Lock()
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._thread_main, daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout) or self._error is not None:
            raise ConnectionError(f"could not connect to viser on port {port}: {self._error!r}") from self._error

    def _thread_main(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_until_complete(self._main())

    async def _main(self) -> None:
        try:
            self.ws = await websockets.connect(
                self._uri, host="127.0.0.1", port=self.port, origin=self._origin,  # type: ignore[arg-type]
                additional_headers=self._headers, subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
            await self.ws.send(msgspec.msgpack.encode(CAMERA))
        except BaseException as exc:
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        try:
            async for raw in self.ws:
                msgs = decode_server_frame(raw)
                now = time.perf_counter()
                with self._lock:
                    self.messages.extend(msgs)
                    self.arrivals.extend([now] * len(msgs))
                for m in msgs:
                    await self._act_like_a_browser(m)
        except websockets.ConnectionClosed:
            pass

    async def _act_like_a_browser(self, m: dict[str, Any]) -> None:
        """The browser's side of the scripts and localStorage requests the studio sends."""
        if m["type"] == "RunJavascriptMessage":
            written = _WRITE_ID_JS.search(m["source"])
            if written:
                self.tab_id = written.group(1)
            handover = _HANDOVER_JS.search(m["source"])
            if handover:
                if self.tab_id is None:
                    self.tab_id = str(uuid.uuid4())
                self.local_storage[handover.group(1)] = self.tab_id
        elif m["type"] == "LocalStorageGetItemRequestMessage":
            await self.ws.send(msgspec.msgpack.encode({
                "type": "LocalStorageGetItemResponseMessage", "value": self.local_storage.get(m["key"]),
                "error": None, "request_uuid": m["request_uuid"]}))
        elif m["type"] == "LocalStorageRemoveItemMessage":
            self.local_storage.pop(m["key"], None)

    def send(self, msg: dict[str, Any]) -> None:
        asyncio.run_coroutine_threadsafe(self.ws.send(msgspec.msgpack.encode(msg)), self._loop).result(5)

    def snapshot(self) -> list[dict[str, Any]]:
        with self._lock:
            return list(self.messages)

    def find(self, type_: str, **match: Any) -> list[dict[str, Any]]:
        """Messages of a type whose fields (or props) equal `match`."""
        out = []
        for m in self.snapshot():
            if m["type"] != type_:
                continue
            props = m.get("props") if isinstance(m.get("props"), dict) else {}
            if all(m.get(k) == v or props.get(k) == v for k, v in match.items()):
                out.append(m)
        return out

    def wait_for(self, pred: Callable[[], Any], timeout: float = WAIT_S) -> Any:
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            r = pred()
            if r:
                return r
            time.sleep(0.01)
        raise TimeoutError("condition not met within the timeout")

    def gui(self, label: str, type_: str | None = None, timeout: float = WAIT_S) -> dict[str, Any]:
        """The creation message of the GUI element with this label."""
        def find() -> list[dict[str, Any]]:
            return [m for m in self.snapshot() if m["type"].startswith("Gui") and m["type"].endswith("Message")
                    and isinstance(m.get("props"), dict) and m["props"].get("label") == label
                    and (type_ is None or m["type"] == type_)]
        return self.wait_for(find, timeout)[-1]

    def set_value(self, label: str, value: Any) -> None:
        """What the browser sends when the user changes an input (or clicks: value True)."""
        self.send({"type": "GuiUpdateMessage", "uuid": self.gui(label)["uuid"], "updates": {"value": value}})

    def click(self, label: str) -> None:
        self.set_value(label, True)

    def upload(self, label: str, filename: str, content: bytes, mime_type: str = "application/octet-stream",
               chunk: int = 512 * 1024) -> None:
        """Upload a file through an upload button, in chunks as the browser does."""
        src = self.gui(label)["uuid"]
        tid = str(uuid.uuid4())
        parts = [content[i:i + chunk] for i in range(0, len(content), chunk)] or [b""]
        self.send({"type": "FileTransferStartUpload", "source_component_uuid": src, "transfer_uuid": tid,
                   "filename": filename, "mime_type": mime_type, "part_count": len(parts),
                   "size_bytes": len(content)})
        for i, p in enumerate(parts):
            self.send({"type": "FileTransferPart", "source_component_uuid": src, "transfer_uuid": tid,
                       "part_index": i, "content": p})

    def downloads(self) -> dict[str, bytes]:
        """Completed file downloads: filename -> bytes."""
        msgs = self.snapshot()
        starts = {m["transfer_uuid"]: m for m in msgs if m["type"] == "FileTransferStartDownload"}
        out = {}
        for tid, start in starts.items():
            parts = sorted((m for m in msgs if m["type"] == "FileTransferPart" and m["transfer_uuid"] == tid),
                           key=lambda m: m["part_index"])
            if len(parts) == start["part_count"]:
                out[start["filename"]] = b"".join(bytes(p["content"]) for p in parts)
        return out

    def close(self) -> None:
        if self._thread.is_alive():  # else the server closed the connection and the loop has ended
            asyncio.run_coroutine_threadsafe(self.ws.close(), self._loop)
        self._thread.join(5)
