"""A replay as one self-contained HTML page (viser's recorder on a dedicated, private server)."""

from __future__ import annotations

import numpy as np
import viser

from studio.server.scene import MM_TO_M, OBJECT_COLOR, MeshGroup, part_color
from studio.session import Replay

#: Frames per second of the recording (the page plays it in real time, looping).
RECORD_FPS = 30.0


def replay_html(replay: Replay, *, speed: float = 0.25) -> bytes:
    """Record `replay` at `speed` x real time into a standalone page that plays with no server.

    A separate ViserServer (loopback, free port, nobody connects) keeps the live studio's traffic
    out of the recording; it is stopped before returning.
    """
    rec = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        rec.scene.set_up_direction("+z")
        span = float(np.ptp(replay.positions_mm[0, :, 0])) * MM_TO_M
        rec.initial_camera.position = (0.22 + 0.5 * span, -0.34 - 0.6 * span, 0.24 + 0.3 * span)
        rec.initial_camera.look_at = (0.0, 0.0, 0.08)
        rec.scene.add_grid("/table", width=0.6 + span, height=0.6, cell_size=0.02, plane="xy")
        group = MeshGroup(rec.scene, "/replay")
        colors = {k: OBJECT_COLOR if p == "object" else part_color(p) for k, p in replay.parts.items()}
        group.set_meshes(replay.meshes, {k: k for k in replay.keys}, colors)
        for i, (text, pos) in enumerate(replay.labels):
            rec.scene.add_label(f"/labels/{i}", text, position=pos * MM_TO_M)
        group.set_poses_wxyz(replay.keys, replay.positions_mm[0], replay.wxyz[0])
        serializer = rec.get_scene_serializer()
        dt = 1.0 / RECORD_FPS
        t = 0.0
        t_end = float(replay.t_s[-1])
        while t <= t_end + 1e-9:
            k = replay.frame_at(t)
            group.set_poses_wxyz(replay.keys, replay.positions_mm[k], replay.wxyz[k])
            serializer.insert_sleep(dt)
            t += dt * speed
        serializer.insert_sleep(1.0)
        return serializer.as_html(dark_mode=False).encode("utf-8")
    finally:
        rec.stop()
