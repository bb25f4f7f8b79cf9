"""The replay's sensor overlay on a hand-made trial: markers where the estimator and the truth put the contacts."""

from __future__ import annotations

import numpy as np
import trimesh
from test_detection import synthetic_trial

from studio.detection import LINK_NAMES
from studio.sensing_replay import sensor_overlay
from studio.session import Replay

OFFSET_MM = np.array([250.0, 0.0, 0.0])


def _replay(trajs, offsets) -> Replay:
    keys, pos, rot = [], [], []
    for n, (tr, off) in enumerate(zip(trajs, offsets, strict=True)):
        prefix = f"run{n}/" if len(trajs) > 1 else ""
        for b, body in enumerate(tr.body_names):
            keys.append(prefix + body)
            pos.append(tr.positions_m[:, b] * 1e3 + off)
            rot.append(tr.wxyz[:, b])
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    return Replay(trajs[0].t_s, keys, dict.fromkeys(keys, "palm"), dict.fromkeys(keys, box),
                  np.stack(pos, axis=1), np.stack(rot, axis=1), [], list(trajs))


def test_the_estimators_markers_sit_where_the_truth_touches_when_it_touches_at_mid_link():
    traj = synthetic_trial()  # the truth touches both distals at mid-link on the inner face, from 0.3 s
    ov = sensor_overlay(_replay([traj], [np.zeros(3)]))
    assert ov is not None and ov.names == list(LINK_NAMES)
    k = len(traj.t_s) - 1
    distal = [1, 3]
    assert ov.estimated_on[k, distal].all() and not ov.estimated_on[k, [0, 2]].any()
    assert ov.truth_on[k, distal].all() and np.isnan(ov.truth_mm[k, [0, 2]]).all()
    assert np.allclose(ov.estimated_mm[k, distal], ov.truth_mm[k, distal], atol=1e-6)
    assert not ov.estimated_on[0].any()  # before the stop nothing is believed
    seg = ov.width_mm[k, 0]
    assert np.allclose(seg, ov.estimated_mm[k, distal], atol=1e-6)  # the width line joins the two contacts
    assert np.isnan(ov.width_mm[0, 0]).all()  # before the grasp decision there is no width
    assert "sensors say **held**" in ov.readout and "simulator **held** (agrees)" in ov.readout
    assert ov.width_text[0].startswith("sensors: width ")


def test_trials_side_by_side_each_get_their_markers_with_their_offset():
    a, b = synthetic_trial(), synthetic_trial(outcome="dropped")
    ov = sensor_overlay(_replay([a, b], [np.zeros(3), OFFSET_MM]))
    assert ov.names == [f"run{n}/{name}" for n in (0, 1) for name in LINK_NAMES]
    assert np.allclose(ov.estimated_mm[:, 4:] - ov.estimated_mm[:, :4], OFFSET_MM, atol=1e-6)
    assert len(ov.width_text) == 2 and ov.width_mm.shape[1] == 2
    assert "**disagrees**" in ov.readout.split("\n\n**Sensors vs simulator")[1]
