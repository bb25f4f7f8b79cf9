"""The grasp estimator's view in the replay: per-link contact markers beside the simulator's, the width
estimate between the fingertips, and the estimator's verdict and detection figures in the readout.

The markers follow a `SensorOverlay` (`Session.sensor_overlay()`, world mm) frame by frame:

* the estimator's marker of each link, a sphere on the link's inner face where the estimator puts its
  contact: grey while it believes no contact, magenta while it does;
* the simulator's marker, a smaller red sphere at the true contact point, shown only while the
  link truly touches;
* from the estimator's grasp decision on, a magenta line between the two fingers' estimated
  contacts, labelled with the width the estimator read (and the simulator's).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import viser

from studio.server.scene import MM_TO_M

ESTIMATED_ON = (230, 40, 200)
ESTIMATED_OFF = (150, 150, 150)
TRUTH_COLOR = (220, 30, 60)
ESTIMATED_RADIUS_M = 0.006
TRUTH_RADIUS_M = 0.004
#: The width label sits in front of the grasp (the view looks along +y), not inside the object.
LABEL_OFFSET_M = np.array([0.0, -0.06, 0.02])
ROOT = "/sensing"


class SensingView:
    """The estimator's markers in a tab's scene and its readout (a markdown in the current GUI folder)."""

    def __init__(self, client: viser.ClientHandle) -> None:
        self.client = client
        self.overlay: Any | None = None
        self.readout = client.gui.add_markdown("")
        self.estimated: dict[str, viser.IcosphereHandle] = {}
        self.truth: dict[str, viser.IcosphereHandle] = {}
        self.widths: list[tuple[viser.LineSegmentsHandle, viser.LabelHandle]] = []

    def load(self, overlay: Any | None) -> None:
        """Replace the markers with those of `overlay` (None: no estimator view for this replay)."""
        self.clear()
        self.overlay = overlay
        if overlay is None:
            return
        scene = self.client.scene
        for name in overlay.names:
            self.estimated[name] = scene.add_icosphere(
                f"{ROOT}/estimated/{name}", radius=ESTIMATED_RADIUS_M, color=ESTIMATED_OFF, subdivisions=2,
                visible=False)
            self.truth[name] = scene.add_icosphere(
                f"{ROOT}/truth/{name}", radius=TRUTH_RADIUS_M, color=TRUTH_COLOR, subdivisions=2, visible=False)
        for r, text in enumerate(overlay.width_text):
            line = scene.add_line_segments(f"{ROOT}/width/{r}", np.zeros((1, 2, 3), dtype=np.float32),
                                           colors=ESTIMATED_ON, thickness=0.0015, visible=False)
            label = scene.add_label(f"{ROOT}/width_label/{r}", text, visible=False, anchor="bottom-center")
            self.widths.append((line, label))
        self.readout.content = overlay.readout

    def show(self, t: float) -> None:
        """Pose and light the markers at replay time t (inside the caller's atomic())."""
        ov = self.overlay
        if ov is None:
            return
        k = ov.frame_at(t)
        for m, name in enumerate(ov.names):
            est = self.estimated[name]
            est.position = ov.estimated_mm[k, m] * MM_TO_M
            est.color = ESTIMATED_ON if ov.estimated_on[k, m] else ESTIMATED_OFF
            est.visible = True
            tru = self.truth[name]
            on = bool(ov.truth_on[k, m]) and bool(np.all(np.isfinite(ov.truth_mm[k, m])))
            if on:
                tru.position = ov.truth_mm[k, m] * MM_TO_M
            tru.visible = on
        for r, (line, label) in enumerate(self.widths):
            seg = ov.width_mm[k, r]
            shown = bool(np.all(np.isfinite(seg)))
            if shown:
                line.points = (seg * MM_TO_M).astype(np.float32)[None]
                label.position = seg.mean(axis=0) * MM_TO_M + LABEL_OFFSET_M
            line.visible = shown
            label.visible = shown

    def hide(self) -> None:
        """Hide every marker (design mode); `show` brings them back."""
        for node in [*self.estimated.values(), *self.truth.values()]:
            node.visible = False
        for line, label in self.widths:
            line.visible = False
            label.visible = False

    def clear(self) -> None:
        for node in [*self.estimated.values(), *self.truth.values()]:
            node.remove()
        for line, label in self.widths:
            line.remove()
            label.remove()
        self.estimated, self.truth, self.widths = {}, {}, []
        self.readout.content = ""
