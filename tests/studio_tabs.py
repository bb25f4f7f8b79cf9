"""Steps the server tests take in a studio tab, through the same handles the browser uses."""

from __future__ import annotations

from viser_client import HeadlessClient

from studio.server.app import StudioApp
from studio.server.tab import StudioTab


def first_tab(app: StudioApp) -> StudioTab:
    """The app's first tab, once its start-up jobs are done."""
    tab = app.wait_for_tabs(1)[0]
    tab.worker.wait_idle()
    return tab


def plan_in_tab(client: HeadlessClient, tab: StudioTab, obj: str, per_object: int, timeout: float = 120):
    """Pick `obj` in the Simulate tab, plan `per_object` grasps on it in the Grasps tab; the pool."""
    client.set_value("Object", obj)
    client.wait_for(lambda: tab.session.object_name == obj, timeout=60)
    client.set_value("Grasps per object", per_object)
    client.wait_for(lambda: tab.grasps.grasps_per_object.value == per_object)
    client.click("Plan grasps on this object")
    client.wait_for(lambda: tab.session.pool is not None, timeout=timeout)
    tab.worker.wait_idle()
    return tab.session.pool
