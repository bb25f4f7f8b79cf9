"""Planar finger kinematics and quasi-static closing against an outline (mm, rad; pure numpy).

The closing plane is the gripper's x-z plane: the palm face is z = 0, the fingers point along
+z when open, finger 0 stands at x = -palm_width/2 and finger 1 at x = +palm_width/2, and both
flex towards x = 0. Links are rectangles of the design's thickness around the line through their
joint axes. Used by the closing preview, `design show`'s ejection verdict and the grasp planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from studio.design import GripperDesign
from studio.mechanism import FingerMechanism, MotorModel, predict_ejection

FINGER_SIDES = (-1.0, 1.0)
LINKS = ("proximal", "distal")


@dataclass(frozen=True)
class FingerGeometry:
    """Link lengths, thickness and base position of one finger in the closing plane."""

    side: float  # -1 for finger 0 (x < 0), +1 for finger 1
    base_x_mm: float
    knuckle_mm: float
    proximal_mm: float
    distal_mm: float
    thickness_mm: float

    @classmethod
    def from_design(cls, design: GripperDesign, finger: int) -> FingerGeometry:
        side = FINGER_SIDES[finger]
        return cls(side, side * design.palm_width_mm / 2, design.knuckle_length_mm,
                   design.proximal_length_mm, design.distal_length_mm, design.link_thickness_mm)

    def direction(self, phi: np.ndarray) -> np.ndarray:
        """Unit vector along a link at absolute flexion phi (…, 2)."""
        phi = np.asarray(phi, dtype=float)
        return np.stack([-self.side * np.sin(phi), np.cos(phi)], axis=-1)

    def inner_normal(self, phi: np.ndarray) -> np.ndarray:
        """Unit normal of a link's palmar (inner) face (…, 2)."""
        phi = np.asarray(phi, dtype=float)
        return np.stack([-self.side * np.cos(phi), -np.sin(phi)], axis=-1)

    def joints(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Proximal joint, distal joint and fingertip positions for angles q (…, 2)."""
        q = np.asarray(q, dtype=float)
        j1 = np.broadcast_to(np.array([self.base_x_mm, self.knuckle_mm]), q.shape[:-1] + (2,))
        j2 = j1 + self.proximal_mm * self.direction(q[..., 0])
        tip = j2 + self.distal_mm * self.direction(q[..., 0] + q[..., 1])
        return j1, j2, tip

    def link_frames(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
        """(start, direction, inner normal, length) of the proximal and distal links."""
        q = np.asarray(q, dtype=float)
        j1, j2, _ = self.joints(q)
        phi1, phi2 = q[..., 0], q[..., 0] + q[..., 1]
        return [
            (j1, self.direction(phi1), self.inner_normal(phi1), self.proximal_mm),
            (j2, self.direction(phi2), self.inner_normal(phi2), self.distal_mm),
        ]

    def link_corners(self, q: np.ndarray) -> list[np.ndarray]:
        """The rectangle (4, 2) of each moving link, for drawing and collision checks."""
        out = []
        h = self.thickness_mm / 2
        for start, d, n, length in self.link_frames(q):
            end = start + length * d
            out.append(np.array([start + h * n, end + h * n, end - h * n, start - h * n]))
        return out

    def knuckle_corners(self) -> np.ndarray:
        h = self.thickness_mm / 2
        x = self.base_x_mm
        return np.array([[x - h, 0.0], [x + h, 0.0], [x + h, self.knuckle_mm], [x - h, self.knuckle_mm]])


def points_in_link(points: np.ndarray, start: np.ndarray, d: np.ndarray, n: np.ndarray, length: float,
                   thickness: float) -> np.ndarray:
    """Boolean mask (K, P) of outline points inside link rectangles given per step (K, 2) frames."""
    rel = points[None, :, :] - start[:, None, :]
    along = np.einsum("kpi,ki->kp", rel, d)
    across = np.einsum("kpi,ki->kp", rel, n)
    return (along >= 0.0) & (along <= length) & (np.abs(across) <= thickness / 2)


def resample_outline(polygon: np.ndarray, spacing_mm: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Points every `spacing_mm` along a closed CCW polygon and the outline's inward unit normals."""
    poly = np.asarray(polygon, dtype=float)
    if len(poly) >= 2 and np.allclose(poly[0], poly[-1]):
        poly = poly[:-1]
    if _signed_area(poly) < 0:
        poly = poly[::-1]
    a, b = poly, np.roll(poly, -1, axis=0)
    seg = b - a
    seg_len = np.linalg.norm(seg, axis=1)
    keep = seg_len > 1e-9
    a, seg, seg_len = a[keep], seg[keep], seg_len[keep]
    counts = np.maximum(1, np.ceil(seg_len / spacing_mm).astype(int))
    idx = np.repeat(np.arange(len(a)), counts)
    frac = np.concatenate([np.arange(c) / c for c in counts])
    pts = a[idx] + seg[idx] * frac[:, None]
    tangent = seg[idx] / seg_len[idx, None]
    inward = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)  # left of the CCW direction
    return pts, inward


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


@dataclass(frozen=True)
class PlanarContact:
    finger: int
    link: str  # "proximal" or "distal"
    point_mm: np.ndarray  # (2,) in the closing plane
    normal: np.ndarray  # (2,) inward normal of the outline at the contact (force direction on the object)
    travel_mm: float
    distance_along_link_mm: float


@dataclass(frozen=True, eq=False)
class PlanarClosing:
    """A quasi-static closing of both fingers against an outline (or in free air)."""

    travel_mm: np.ndarray  # (T,)
    q_rad: np.ndarray  # (T, 2 fingers, 2 joints)
    tendon_force_n: np.ndarray  # (T, 2 fingers)
    blocked: np.ndarray  # (T, 2 fingers, 2 links) bool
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


def _close_one_finger(mech: FingerMechanism, geom: FingerGeometry, pts: np.ndarray | None,
                      normals: np.ndarray | None, f_max: float, travel_grid: np.ndarray, finger: int):
    blocked = [False, False]
    q_b = [0.0, 0.0]
    qs, fs, bl = [], [], []
    contacts: list[PlanarContact] = []
    end_reason = "reached the travel limit"

    def state_at(u: float):
        return mech.close(u, (blocked[0], blocked[1]), (q_b[0], q_b[1]))

    def hits(q: np.ndarray) -> list[np.ndarray]:
        if pts is None:
            return [np.zeros((len(q), 0), bool), np.zeros((len(q), 0), bool)]
        frames = geom.link_frames(q)
        return [points_in_link(pts, s, d, n, length, geom.thickness_mm) for s, d, n, length in frames]

    prev_u = 0.0
    prev_state = state_at(0.0)
    for u in travel_grid:
        st = state_at(float(u))
        if st.tendon_force_n > f_max:
            # the motor stalls between prev_u and u: find where the force reaches f_max
            lo, hi = prev_u, float(u)
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if state_at(mid).tendon_force_n > f_max:
                    hi = mid
                else:
                    lo = mid
            st = state_at(lo)
            end_reason = "motor stalled"
            qs.append(st.q_rad)
            fs.append(min(st.tendon_force_n, f_max))
            bl.append(tuple(blocked))
            break
        q = np.array([st.q_rad])
        inside = hits(q)
        new_hit = [(not blocked[i]) and bool(inside[i][0].any()) for i in range(2)]
        if any(new_hit):
            lo, hi = prev_u, float(u)
            for _ in range(25):
                mid = 0.5 * (lo + hi)
                m_in = hits(np.array([state_at(mid).q_rad]))
                if any((not blocked[i]) and m_in[i][0].any() for i in range(2)):
                    hi = mid
                else:
                    lo = mid
            st_hi = state_at(hi)
            st_lo = state_at(lo)
            h_in = hits(np.array([st_hi.q_rad]))
            for i in range(2):
                if blocked[i] or not h_in[i][0].any():
                    continue
                sel = h_in[i][0]
                assert pts is not None and normals is not None
                p = pts[sel].mean(axis=0)
                nrm = normals[sel].sum(axis=0)
                nrm = nrm / (np.linalg.norm(nrm) + 1e-12)
                start, d, _, _ = geom.link_frames(np.array(st_lo.q_rad))[i]
                contacts.append(PlanarContact(finger, LINKS[i], p, nrm, hi, float(np.dot(p - start, d))))
                blocked[i] = True
                q_b[i] = st_lo.q_rad[i]
            st = state_at(lo)
            prev_state = st
            if all(blocked):
                qs.append(st.q_rad)
                fs.append(st.tendon_force_n if math.isfinite(st.tendon_force_n) else f_max)
                bl.append(tuple(blocked))
                end_reason = "both links blocked"
                break
            if blocked[1]:
                # The object is held fixed: turning the proximal further would push the touching
                # distal into it (GraspIt!'s auto-grasp rule; the paper's Fig. 10, right).
                qs.append(st.q_rad)
                fs.append(st.tendon_force_n if math.isfinite(st.tendon_force_n) else f_max)
                bl.append(tuple(blocked))
                end_reason = "distal contact stops the finger"
                break
            # continue from the contact travel with the link held
            st = state_at(float(u))
            if st.tendon_force_n > f_max:
                qs.append(prev_state.q_rad)
                fs.append(f_max)
                bl.append(tuple(blocked))
                end_reason = "motor stalled"
                break
        if st.stalled:
            qs.append(st.q_rad)
            fs.append(f_max)
            bl.append(tuple(blocked))
            end_reason = "mechanism stopped (blocked or at its stops)"
            break
        qs.append(st.q_rad)
        fs.append(st.tendon_force_n)
        bl.append(tuple(blocked))
        prev_u, prev_state = float(u), st
    return np.array(qs), np.array(fs), np.array(bl), contacts, end_reason


def close_against_outline(
    design: GripperDesign,
    polygon_mm: np.ndarray | None,
    *,
    mechanism: str | None = None,
    num_steps: int = 80,
    spacing_mm: float = 0.5,
) -> PlanarClosing:
    """Close both fingers with the quasi-static law until both links touch, the motor stalls or
    the fingers reach their stops. `polygon_mm` is the object's outline in the closing plane
    (None: free air). The object is held fixed: this is the planner's kinematic closing."""
    mech = FingerMechanism.from_design(design, mechanism)
    f_max = MotorModel.from_design(design).max_force_n
    u_end = mech.full_closing_travel_mm() * 1.6 + 1.0
    travel_grid = np.linspace(u_end / num_steps, u_end, num_steps)
    pts = normals = None
    notes: list[str] = []
    initial_overlap = False
    if polygon_mm is not None:
        pts, normals = resample_outline(polygon_mm, spacing_mm)
        initial_overlap = _overlaps_static(design, pts)
    per_finger = []
    for finger in (0, 1):
        geom = FingerGeometry.from_design(design, finger)
        per_finger.append(_close_one_finger(mech, geom, pts, normals, f_max, travel_grid, finger))
    length = max(len(pf[0]) for pf in per_finger)

    def pad(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a, np.repeat(a[-1:], length - len(a), axis=0)]) if len(a) < length else a

    q = np.stack([pad(pf[0]) for pf in per_finger], axis=1)
    f = np.stack([pad(pf[1]) for pf in per_finger], axis=1)
    b = np.stack([pad(pf[2]) for pf in per_finger], axis=1)
    collide = fingers_interfere(design, q[-1])
    if collide:
        notes.append("the two fingers overlap at the end of the closing")
    return PlanarClosing(
        travel_mm=travel_grid[:length] if length <= len(travel_grid) else travel_grid,
        q_rad=q, tendon_force_n=f, blocked=b,
        contacts=tuple(per_finger[0][3] + per_finger[1][3]),
        fingers_collide=collide, end_reason=(per_finger[0][4], per_finger[1][4]),
        initial_overlap=initial_overlap, notes=tuple(notes),
    )


def _overlaps_static(design: GripperDesign, pts: np.ndarray) -> bool:
    """Whether the outline already cuts the palm (z < 0), a knuckle or an open link."""
    if (pts[:, 1] < 0).any():
        return True
    for finger in (0, 1):
        geom = FingerGeometry.from_design(design, finger)
        k = geom.knuckle_corners()
        if ((pts[:, 0] >= k[0, 0]) & (pts[:, 0] <= k[1, 0]) & (pts[:, 1] <= k[2, 1])).any():
            return True
        for s, d, n, length in geom.link_frames(np.array([design.open_stops_rad])):
            if points_in_link(pts, s, d, n, length, geom.thickness_mm).any():
                return True
    return False


def fingers_interfere(design: GripperDesign, q_fingers: np.ndarray) -> bool:
    """Whether finger 0's links overlap finger 1's at angles q (2 fingers, 2 joints) (paper Fig. 8b)."""
    g0, g1 = FingerGeometry.from_design(design, 0), FingerGeometry.from_design(design, 1)
    return geometries_interfere(g0, g1, q_fingers)


def geometries_interfere(g0: FingerGeometry, g1: FingerGeometry, q_fingers: np.ndarray) -> bool:
    """`fingers_interfere` on two finger geometries (e.g. the grasp estimator's copy of the design's)."""
    rects0 = g0.link_corners(np.asarray(q_fingers[0]))
    rects1 = g1.link_corners(np.asarray(q_fingers[1]))
    return any(_convex_overlap(a, b) for a in rects0 for b in rects1)


def _convex_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex polygons (4, 2)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        axes = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        for ax in axes:
            pa, pb = a @ ax, b @ ax
            if pa.max() < pb.min() - 1e-9 or pb.max() < pa.min() - 1e-9:
                return False
    return True


def circle_outline(radius_mm: float, centre_mm: tuple[float, float], sides: int = 96) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    return np.stack([centre_mm[0] + radius_mm * np.cos(t), centre_mm[1] + radius_mm * np.sin(t)], axis=1)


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
