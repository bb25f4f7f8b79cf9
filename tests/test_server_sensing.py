"""The replay's sensor view: the estimator's contact markers beside the simulator's, its width and readout."""

from __future__ import annotations

import numpy as np

from studio.detection import LINK_NAMES, score_run, true_contacts
from studio.server.sensing_view import ESTIMATED_OFF, ESTIMATED_ON
from studio.server.tab import StudioTab


def _simulated(app, client) -> StudioTab:
    tab = sorted(app.wait_for_tabs(1), key=lambda t: t.client.client_id)[0]
    tab.worker.wait_idle()
    client.set_value("Object", "tennis_ball")  # the default bottle is swept along unseen (docs/sensing.md)
    client.wait_for(lambda: tab.session.object_name == "tennis_ball")
    tab.worker.wait_idle()
    client.click("Simulate")
    client.wait_for(lambda: tab.session.replay is not None and tab.player.sensing.overlay is not None, timeout=120)
    tab.worker.wait_idle()
    return tab


def _sent_colors(client, node: str) -> list[tuple[int, ...]]:
    """Every colour the client was sent for a scene node (its creation, then its updates)."""
    out = []
    for m in client.snapshot():
        if m.get("name") != node:
            continue
        if m["type"] == "IcosphereMessage":
            out.append(tuple(m["props"]["color"]))
        elif m["type"] == "SceneNodeUpdateMessage" and "color" in m["updates"]:
            out.append(tuple(m["updates"]["color"]))
    return out


def test_after_a_simulate_the_markers_show_the_estimators_contacts_and_the_truths_at_a_frame(app, client):
    tab = _simulated(app, client)
    view = tab.player.sensing
    overlay = view.overlay
    traj = tab.session.last_trajectory
    assert overlay.names == list(LINK_NAMES) and set(view.estimated) == set(LINK_NAMES) == set(view.truth)
    _, run = score_run(traj)
    believed = run.contacts.reshape(len(traj.t_s), 4)
    assert believed.any(), "the default simulate should give the estimator a contact to show"
    k = int(np.flatnonzero(believed.any(axis=1))[-1])  # the last frame with a contact believed
    t = float(traj.t_s[k])
    tab.player.time.value = t
    kk = overlay.frame_at(t)
    assert kk == k
    for m, name in enumerate(LINK_NAMES):
        est = view.estimated[name]
        assert est.visible
        assert tuple(est.color) == (ESTIMATED_ON if believed[k, m] else ESTIMATED_OFF)
        truth_on = bool(true_contacts(traj)[k].reshape(4)[m])
        assert view.truth[name].visible is truth_on
    # the estimator's marker of a touching link sits on that link: within a link's length of the
    # simulator's contact point on the same link
    both = believed[k] & true_contacts(traj)[k].reshape(4)
    for m in np.flatnonzero(both):
        gap_m = np.linalg.norm(view.estimated[LINK_NAMES[m]].position - view.truth[LINK_NAMES[m]].position)
        assert gap_m < tab.session.design.distal_length_mm * 1e-3
    # the client was told: a lit marker on every believed link
    on = [name for m, name in enumerate(LINK_NAMES) if believed[k, m]]
    client.wait_for(lambda: all(_sent_colors(client, f"/sensing/estimated/{n}")[-1:] == [ESTIMATED_ON] for n in on))


def test_the_readout_gives_the_verdict_against_the_simulator_and_the_width_line_spans_the_grasp(app, client):
    tab = _simulated(app, client)
    view = tab.player.sensing
    traj = tab.session.last_trajectory
    score, run = score_run(traj)
    text = view.readout.content
    assert f"sensors say **{run.estimate.outcome}**" in text and f"simulator **{traj.outcome}**" in text
    assert ("agrees" in text) and ("precision" in text) and ("detection delay" in text)
    tab.player.time.value = float(traj.t_s[-1])
    line, label = view.widths[0]
    if np.isfinite(run.estimate.width_mm) and not np.isfinite(run.estimate.slip_t_s):
        assert line.visible and label.visible
        assert f"width {run.estimate.width_mm:.0f} mm" in label.text
        # the segment joins the two fingers' estimated contacts: as wide as the estimate at the decision
        seg = np.asarray(line.points).reshape(2, 3)
        assert np.linalg.norm(seg[1] - seg[0]) * 1e3 > 0.5 * abs(run.estimate.width_mm)
    else:
        assert not line.visible
    tab.player.show_design()
    assert not any(n.visible for n in view.estimated.values())
