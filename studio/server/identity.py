"""Which browser tab a client is: a tab id kept in the tab's sessionStorage, read over viser's websocket.

A browser keeps sessionStorage per tab and across reloads of that tab, so the id names the tab's
autosave slot: a reload (or a server restart) brings back the design that tab made, and two tabs
never write over each other's design. viser 1.1.1 reads the client's localStorage but not its
sessionStorage, so a small script copies the tab id into a localStorage key named after the viser
client id; the server reads that key once and removes it.
"""

from __future__ import annotations

import json
import re
import uuid

import viser
from viser import _messages

#: sessionStorage key of the tab id.
TAB_ID_KEY = "gripper-studio-tab"
#: localStorage key (viser adds its own prefix) through which a client hands its tab id over.
HANDOVER_KEY = "gripper-studio-tab-for-{client_id}"
#: How long a tab waits for its browser to answer before it keeps the new id it started with (a page
#: loading in software WebGL on a busy machine can take tens of seconds to run the script).
ANSWER_TIMEOUT_S = 120.0
_ID_RE = re.compile(r"^[A-Za-z0-9-]{1,64}$")

_READ_JS = """(function () {{
  var key = {key}, id = null;
  try {{ id = sessionStorage.getItem(key); }} catch (e) {{}}
  if (!id || !/^[A-Za-z0-9-]{{1,64}}$/.test(id)) {{
    id = (self.crypto && crypto.randomUUID) ? crypto.randomUUID()
      : Date.now().toString(36) + "-" + Math.random().toString(36).slice(2);
    try {{ sessionStorage.setItem(key, id); }} catch (e) {{}}
  }}
  try {{ localStorage.setItem({prefix} + {handover}, id); }} catch (e) {{}}
}})();"""

_WRITE_JS = "try {{ sessionStorage.setItem({key}, {value}); }} catch (e) {{}}"

#: viser's client prefixes the keys of its localStorage API with this (client/src/MessageHandler.tsx).
_VISER_STORAGE_PREFIX = "viser-user:"


def _run_js(client: viser.ClientHandle, source: str) -> None:
    # viser 1.1.1 has no public call for this message; it is the one its own plotly support sends.
    client._websock_connection.queue_message(_messages.RunJavascriptMessage(source=source))  # noqa: SLF001
    client.flush()


def new_tab_id() -> str:
    return str(uuid.uuid4())


def read_tab_id(client: viser.ClientHandle, timeout_s: float = ANSWER_TIMEOUT_S) -> tuple[str, bool]:
    """The tab's id and whether the browser remembered it (False: a new id was given).

    A browser that does not answer in time (scripts, a blocked storage) gets a new id for this
    connection.
    """
    handover = HANDOVER_KEY.format(client_id=client.client_id)
    _run_js(client, _READ_JS.format(key=json.dumps(TAB_ID_KEY), prefix=json.dumps(_VISER_STORAGE_PREFIX),
                                    handover=json.dumps(handover)))
    try:
        value = client.local_storage.get_item(handover, timeout=timeout_s)
    except (TimeoutError, RuntimeError):
        value = None
    if value is not None:
        client.local_storage.remove_item(handover)
    if value is not None and _ID_RE.match(value):
        return value, True
    return new_tab_id(), False


def give_new_tab_id(client: viser.ClientHandle) -> str:
    """Write a new id into the tab's sessionStorage (a duplicated browser tab shares its original's)."""
    fresh = new_tab_id()
    _run_js(client, _WRITE_JS.format(key=json.dumps(TAB_ID_KEY), value=json.dumps(fresh)))
    return fresh
