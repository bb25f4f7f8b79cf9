"""The closing of both fingers against one outline, for the preview and `design show` (mm, rad).

The one quasi-static closing solver is `studio.grasp.closing.close_outlines` (the planner's);
`close_against_outline` runs it on a single outline (or in free air) and lays the result out as
a joint-angle history with named contacts. `ejection_verdict` closes on the reference bottle and
applies the Birglen-Gosselin check. The kinematics (`FingerGeometry`, ...) live in `studio.finger`
and are re-exported here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from studio.design import GripperDesign
from studio.finger import (
    FINGER_SIDES,
    LINKS,
    FingerGeometry,
    circle_outline,
    fingers_interfere,
    resample_outline,
)
from studio.grasp.closing import END_REASONS, close_outlines
from studio.mechanism import FingerMechanism, MotorModel, predict_ejection

__all__ = [
    "FINGER_SIDES", "LINKS", "REFERENCE_OBJECT", "EjectionVerdict", "FingerGeometry", "PlanarClosing",
    "PlanarContact", "ReferenceCylinder", "circle_outline", "close_against_outline", "ejection_verdict",
    "fingers_interfere", "resample_outline",
]


@dataclass(frozen=True)
class PlanarContact:
    finger: int
    link: str  # "proximal" or "distal"
    point_mm: np.ndarray  # (2,) in the closing plane
    normal: np.ndarray  # (2,) force direction on the object (see `BatchClosing.contact_normal`)
    travel_mm: float  # tendon travel of that finger when the link touched
    distance_along_link_mm: float


@dataclass(frozen=True, eq=False)
class PlanarClosing:
    """A quasi-static closing of both fingers against an outline (or in free air)."""

    travel_mm: np.ndarray  # (T,) tendon travel, the larger of the two fingers' (equal in free air)
    q_rad: np.ndarray  # (T, 2 fingers, 2 joints), from the first step of the closing to its end
    contacts: tuple[PlanarContact, ...]
    fingers_collide: bool
    end_reason: tuple[str, str]
    initial_overlap: bool = False
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def final_q_rad(self) -> np.ndarray:
        return self.q_rad[-1]

    def contact_links(self) -> set[tuple[int, str]]:
        return {(c.finger, c.link) for c in self.contacts}


def close_against_outline(
    design: GripperDesign,
    polygon_mm: np.ndarray | None,
    *,
    mechanism: str | None = None,
    spacing_mm: float = 0.5,
) -> PlanarClosing:
    """Close both fingers with the quasi-static law until both links touch, the motor stalls or
    the fingers reach their stops. `polygon_mm` is the object's outline in the closing plane
    (None: free air). The object is held fixed: this is the planner's kinematic closing."""
    mech = FingerMechanism.from_design(design, mechanism)
    if polygon_mm is None:
        pts, normals = np.zeros((0, 2)), np.zeros((0, 2))
    else:
        pts, normals = resample_outline(polygon_mm, spacing_mm)
    res = close_outlines(design, pts, normals, np.zeros(len(pts), dtype=np.int64), 1, mechanism=mechanism)
    q = res.q_history_rad[0]
    keep = np.concatenate([[True], np.any(np.abs(np.diff(q, axis=0)) > 0.0, axis=(1, 2))])
    q = q[keep]
    travel = np.array([max(mech.tendon_travel_mm(qk[0]), mech.tendon_travel_mm(qk[1])) for qk in q])
    contacts = tuple(
        PlanarContact(f, LINKS[k], res.contact_point_mm[0, f, k], res.contact_normal[0, f, k],
                      mech.tendon_travel_mm(res.contact_q_rad[0, f, k]), float(res.contact_along_mm[0, f, k]))
        for f in (0, 1) for k in (0, 1) if res.contact_mask[0, f, k])
    collide = bool(res.fingers_collide[0])
    return PlanarClosing(
        travel_mm=travel, q_rad=q, contacts=contacts, fingers_collide=collide,
        end_reason=(END_REASONS[res.end_code[0, 0]], END_REASONS[res.end_code[0, 1]]),
        initial_overlap=bool(res.initial_overlap[0]),
        notes=("the two fingers overlap at the end of the closing",) if collide else (),
    )


#: The reference object of `design show`'s ejection verdict: an empty 500 mL PET bottle lying
#: across the fingers (Ø65 mm), pressed 2 mm off the palm face — the paper's hard case.
@dataclass(frozen=True)
class ReferenceCylinder:
    name: str
    radius_mm: float
    palm_gap_mm: float


REFERENCE_OBJECT = ReferenceCylinder("empty PET bottle (Ø65 mm)", 32.5, 2.0)


@dataclass(frozen=True)
class EjectionVerdict:
    object_name: str
    mechanism: str
    verdict: str  # "stable", "ejection risk", "weak (distal only)", "unbalanced (proximal only)", "no grasp"
    reason: str
    contacts: tuple[str, ...]
    proximal_force_n: float | None
    distal_force_n: float | None


def ejection_verdict(design: GripperDesign, mechanism: str | None = None) -> EjectionVerdict:
    """Close on the reference bottle, then apply the Birglen-Gosselin check at stall force."""
    ref = REFERENCE_OBJECT
    outline = circle_outline(ref.radius_mm, (0.0, ref.radius_mm + ref.palm_gap_mm))
    result = close_against_outline(design, outline, mechanism=mechanism)
    mech = FingerMechanism.from_design(design, mechanism)
    name = mech.name
    touched = sorted({c.link for c in result.contacts if c.finger == 0})
    labels = tuple(f"finger {c.finger} {c.link}" for c in result.contacts)
    if result.initial_overlap:
        return EjectionVerdict(ref.name, name, "no grasp", "the object does not fit between the open fingers",
                               labels, None, None)
    if not touched:
        return EjectionVerdict(ref.name, name, "no grasp", "no link reaches the object", labels, None, None)
    if touched == ["distal"]:
        return EjectionVerdict(ref.name, name, "weak (distal only)",
                               "only the distal links touch: a fingertip grasp (paper Fig. 10, right)",
                               labels, None, None)
    if touched == ["proximal"]:
        return EjectionVerdict(ref.name, name, "unbalanced (proximal only)",
                               "only the proximal links touch: the contact forces push the object out "
                               "(paper Fig. 1)", labels, None, None)
    f_max = MotorModel.from_design(design).max_force_n
    q = result.final_q_rad[0]
    net = mech.joint_torques_nmm(f_max) - mech.spring_torques_nmm(q)
    c = {cc.link: cc for cc in result.contacts if cc.finger == 0}
    check = predict_ejection(net, max(c["proximal"].distance_along_link_mm, 1e-3),
                             max(c["distal"].distance_along_link_mm, 1e-3), design.proximal_length_mm, q[1])
    verdict = "ejection risk" if check.ejects else "stable"
    return EjectionVerdict(ref.name, name, verdict, check.reason, labels,
                           check.proximal_force_n, check.distal_force_n)
