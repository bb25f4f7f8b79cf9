"""The one quasi-static closing solver: both fingers against many 2-D outlines (mm, rad; x-z plane).

Frame and links from `studio.finger` (link rectangles of the design's thickness), the mechanism's
closing law `FingerMechanism.close`, the motor's force limit. The planner closes thousands of
candidate outlines per design with it; the preview and `design show` close one
(`studio.planar.close_against_outline`). It is organised for the many:

* The free closing path q(u) is the same for every outline: it is sampled once per design from the
  closing law (`ClosingModel`), and so is the distal angle a finger reaches once its proximal link
  is held (at the stop or at motor stall), as a table over the held proximal angle.
* Phase A (both links free): the proximal link turns about its fixed joint, so the angle at which
  each outline point enters its rectangle is closed-form; the distal link's compound motion is
  tested on the sampled path and refined by bisection.
* Phase B (proximal held): the distal turns about the fixed distal joint, closed-form again.
* A distal contact stops the finger: the proximal cannot turn further without pushing the distal
  into the object, which the planner holds fixed (GraspIt!'s auto-grasp rule; the paper's Fig. 10,
  right: "quick closure of the distal link leaves no time for proximal links to make contacts").

Finger 1 is finger 0 mirrored (x -> -x), so both are computed with finger 0's formulas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from studio.design import GripperDesign
from studio.finger import FINGER_SIDES, FingerGeometry, finger_links, finger_rectangles, fingers_overlap
from studio.mechanism import FingerMechanism, MotorModel
from studio.mechanisms import mechanism_name

#: Samples of the shared free closing path (phase A).
NUM_PATH_SAMPLES = 24
#: Samples recorded for the held-proximal phase (phase B) of the joint history.
NUM_PHASE_B_SAMPLES = 8
#: Outline points that enter within this depth of the first one belong to the same contact patch.
PATCH_TOL_MM = 0.5
#: Held-proximal angles at which the reachable distal angle is tabulated.
NUM_REACH_SAMPLES = 9
_BISECTION_STEPS = 10
_LINK_NAMES = ("proximal", "distal")

END_FREE = "closed without touching (reached the stops or motor stall)"
END_BOTH = "both links blocked"
END_DISTAL = "distal contact stops the finger"
END_PROXIMAL_ONLY = "proximal blocked; the distal reached its stop or motor stall without contact"
END_REASONS = (END_FREE, END_BOTH, END_DISTAL, END_PROXIMAL_ONLY)


@dataclass(frozen=True, eq=False)
class ClosingModel:
    """Per-design data shared by every closing: geometry, sampled free path and reach table."""

    base_x_mm: float  # finger 0's joint x (negative)
    knuckle_mm: float
    proximal_mm: float
    distal_mm: float
    half_thickness_mm: float
    path_q_rad: np.ndarray  # (K, 2) free closing path
    path_travel_mm: np.ndarray  # (K,)
    reach_q1_rad: np.ndarray  # (R,) held proximal angles
    reach_q2_rad: np.ndarray  # (R,) distal angle reached with the proximal held there
    mechanism: str

    @classmethod
    def from_design(cls, design: GripperDesign, mechanism: str | None = None) -> ClosingModel:
        return _model_cached(design, mechanism_name(design, mechanism))

    def reach_q2(self, q1: np.ndarray) -> np.ndarray:
        return np.interp(q1, self.reach_q1_rad, self.reach_q2_rad)

    def path_at(self, s: np.ndarray) -> np.ndarray:
        """q (…, 2) at fractional path index s (linear between samples)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, len(self.path_q_rad) - 1.0)
        k = np.minimum(np.floor(s).astype(int), len(self.path_q_rad) - 2)
        t = (s - k)[..., None]
        return self.path_q_rad[k] * (1 - t) + self.path_q_rad[k + 1] * t


@lru_cache(maxsize=64)
def _model_cached(design: GripperDesign, mechanism: str) -> ClosingModel:
    mech = FingerMechanism.from_design(design, mechanism)
    f_max = MotorModel.from_design(design).max_force_n
    u_hi = 3.0 * mech.full_closing_travel_mm() + 10.0

    def ok(u: float, blocked=(False, False), qb=(0.0, 0.0)) -> bool:
        st = mech.close(u, blocked, qb)
        return (not st.stalled) and st.tendon_force_n <= f_max

    def last_ok(blocked=(False, False), qb=(0.0, 0.0)) -> float:
        lo, hi = 0.0, u_hi
        if ok(hi, blocked, qb):
            return hi
        if not ok(lo, blocked, qb):
            return 0.0
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if ok(mid, blocked, qb):
                lo = mid
            else:
                hi = mid
        return lo

    u_end = last_ok()
    travel = np.linspace(0.0, u_end, NUM_PATH_SAMPLES)
    q = np.array([mech.close(float(u)).q_rad for u in travel])
    q = np.maximum.accumulate(q, axis=0)  # the closing law is monotone; guard round-off
    q1s = np.linspace(mech.q_open_rad[0], mech.q_max_rad[0], NUM_REACH_SAMPLES)
    q2s = []
    for q1 in q1s:
        u = last_ok((True, False), (float(q1), 0.0))
        q2s.append(mech.close(u, (True, False), (float(q1), 0.0)).q_rad[1])
    g = FingerGeometry.from_design(design, 0)
    return ClosingModel(g.base_x_mm, g.knuckle_mm, g.proximal_mm, g.distal_mm, g.thickness_mm / 2, q, travel,
                        q1s, np.array(q2s), mech.name)


@dataclass(frozen=True, eq=False)
class BatchClosing:
    """Closings of C candidate outlines; per candidate c and finger f (arrays lead with C, 2)."""

    q_final_rad: np.ndarray  # (C, 2 fingers, 2 joints)
    contact_mask: np.ndarray  # (C, 2 fingers, 2 links) bool
    contact_point_mm: np.ndarray  # (C, 2, 2, 2) in the gripper's x-z plane
    contact_normal: np.ndarray  # (C, 2, 2, 2) force direction on the object: the link face's normal, or
    # the outline's inward normal where the link's end touches
    contact_along_mm: np.ndarray  # (C, 2, 2) distance of the contact from the link's joint
    contact_q_rad: np.ndarray  # (C, 2, 2, 2) joint angles when that link touched
    end_code: np.ndarray  # (C, 2) index into END_REASONS
    q_history_rad: np.ndarray  # (C, H, 2, 2)
    free_mask: np.ndarray  # (C, H, 2) sample is free motion of that finger (before any link blocks)
    initial_overlap: np.ndarray  # (C,) the outline cuts the palm, a knuckle or an open link
    fingers_collide: np.ndarray  # (C,) the two fingers overlap at the end

    def __len__(self) -> int:
        return len(self.q_final_rad)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _entry_angle(rel_x: np.ndarray, rel_z: np.ndarray, phi0: np.ndarray, length: float, h: float) -> np.ndarray:
    """Rotation (≥ 0) of a finger-0 link about its joint, from angle phi0, until each point enters
    its rectangle [0, length] x [-h, h] (inf if never). rel = point - joint."""
    r = np.hypot(rel_x, rel_z)
    gamma = np.arctan2(rel_x, rel_z)  # angle from +z towards +x, like the link's flexion
    delta = _wrap(gamma - phi0)
    reach = delta - np.arcsin(np.minimum(h / np.maximum(r, 1e-12), 1.0))
    valid = (r <= math.hypot(length, h)) & (reach >= -1e-9) & (delta <= np.pi)
    return np.where(valid, np.maximum(reach, 0.0), np.inf)


def _inside(rel_x, rel_z, phi, length, h):
    s, c = np.sin(phi), np.cos(phi)
    along = rel_x * s + rel_z * c
    across = rel_x * c - rel_z * s
    return (along >= 0.0) & (along <= length) & (np.abs(across) <= h)


def _segment_min(values: np.ndarray, seg: np.ndarray, num: int) -> np.ndarray:
    out = np.full(num, np.inf)
    np.minimum.at(out, seg, values)
    return out


def _patch(points, normals, seg, member, num):
    """Mean point, summed (unit) normal and normal coherence |Σn|/count (1: all alike, ~0: they
    cancel, as on both faces of a thin wall) of the member points of each segment."""
    w = member.astype(float)
    cnt = np.bincount(seg, weights=w, minlength=num)
    p = np.stack([np.bincount(seg, weights=w * points[:, i], minlength=num) for i in (0, 1)], axis=1)
    n = np.stack([np.bincount(seg, weights=w * normals[:, i], minlength=num) for i in (0, 1)], axis=1)
    p = p / np.maximum(cnt, 1)[:, None]
    norm = np.linalg.norm(n, axis=1)
    n = n / np.maximum(norm, 1e-12)[:, None]
    return p, n, norm / np.maximum(cnt, 1)


#: Within this distance of a link's far end a contact patch may be the link's corner on the
#: object (two outline spacings: the patch a corner cuts in one bisection step).
END_ZONE_MM = 3.0
#: Below this |Σn|/count the outline normals of a contact patch disagree too much to give it a
#: direction (0.5: a spread of about ±60°).
MIN_PATCH_COHERENCE = 0.5
#: Slack of the face-normal-in-patch-cone test [rad] (outline resampling, bisection tolerance).
CONE_SLACK_RAD = np.radians(3.0)


def _face_normal_in_patch_cone(normals: np.ndarray, seg: np.ndarray, member: np.ndarray, face_n: np.ndarray,
                               num: int) -> np.ndarray:
    """Per segment, whether the face normal (num, 2) lies within the angular range of the outline
    normals of the member points and their neighbours along the outline (their signed angles from
    it span zero, within CONE_SLACK_RAD): the neighbours bring in an object corner's other side."""
    core = np.flatnonzero(member)
    idx = np.concatenate([core - 1, core, core + 1])
    owner = np.concatenate([core, core, core])
    ok = (idx >= 0) & (idx < len(seg))
    idx, owner = idx[ok], owner[ok]
    idx = idx[seg[idx] == seg[owner]]
    f = face_n[seg[idx]]
    nn = normals[idx]
    ang = np.arctan2(f[:, 0] * nn[:, 1] - f[:, 1] * nn[:, 0], np.einsum("ij,ij->i", f, nn))
    lo = np.full(num, np.inf)
    hi = np.full(num, -np.inf)
    np.minimum.at(lo, seg[idx], ang)
    np.maximum.at(hi, seg[idx], ang)
    return (lo <= CONE_SLACK_RAD) & (hi >= -CONE_SLACK_RAD)


def _proximal_entry(m: ClosingModel, pts: np.ndarray, seg: np.ndarray,
                    num: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Phase A, proximal: each point's entry angle (closed form), each candidate's first one, and
    the path parameter s at which the proximal meets it (inverted through the monotone path q1(s))."""
    h, L1 = m.half_thickness_mm, m.proximal_mm
    path = m.path_q_rad
    K = len(path)
    rx, rz = pts[:, 0] - m.base_x_mm, pts[:, 1] - m.knuckle_mm
    phi_e = _entry_angle(rx, rz, np.full(len(pts), path[0, 0]), L1, h) + path[0, 0]
    phi_p = _segment_min(phi_e, seg, num)
    q1_path = path[:, 0]
    k_hi = np.searchsorted(q1_path, np.where(np.isfinite(phi_p), phi_p, np.inf), side="left")
    reached = k_hi < K
    k_hi = np.clip(k_hi, 1, K - 1)
    dq = q1_path[k_hi] - q1_path[k_hi - 1]
    frac = np.where(dq > 1e-15, (phi_p - q1_path[k_hi - 1]) / np.where(dq > 1e-15, dq, 1.0), 1.0)
    s_p = np.where(reached & np.isfinite(phi_p), k_hi - 1 + np.clip(frac, 0.0, 1.0), np.inf)
    s_p = np.where(np.isfinite(phi_p) & (phi_p <= q1_path[0] + 1e-12), 0.0, s_p)
    return phi_e, phi_p, s_p


def _distal_hits(m: ClosingModel, pts: np.ndarray, s_pt: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Whether points `sel` are inside the distal link at path parameters `s_pt` (one per point)."""
    q = m.path_at(s_pt)
    jj = _distal_joint(m, q)
    return _inside(pts[sel, 0] - jj[:, 0], pts[sel, 1] - jj[:, 1], q[:, 0] + q[:, 1], m.distal_mm,
                   m.half_thickness_mm)


def _distal_entry(m: ClosingModel, pts: np.ndarray, seg: np.ndarray, num: int, s_p: np.ndarray) -> np.ndarray:
    """Phase A, distal: the path parameter at which the distal first meets each candidate; tested on
    the sampled path, then bisected inside the first hit interval where it can precede the proximal."""
    h, L2 = m.half_thickness_mm, m.distal_mm
    path = m.path_q_rad
    K = len(path)
    phi2 = path[:, 0] + path[:, 1]
    j2 = _distal_joint(m, path)
    # along = p·d - j2·d and across = p·n - j2·n for every point and sample, as two small matmuls
    d_k = np.stack([np.sin(phi2), np.cos(phi2)])  # (2, K)
    n_k = np.stack([np.cos(phi2), -np.sin(phi2)])
    off_d = np.einsum("ki,ik->k", j2, d_k)
    off_n = np.einsum("ki,ik->k", j2, n_k)
    pts32 = pts.astype(np.float32)
    first_k = np.full(len(pts), K, dtype=np.int64)
    chunk = max(1, 400_000 // K)
    for a in range(0, len(pts), chunk):
        b = min(a + chunk, len(pts))
        along = pts32[a:b] @ d_k.astype(np.float32) - off_d.astype(np.float32)
        across = np.abs(pts32[a:b] @ n_k.astype(np.float32) - off_n.astype(np.float32))
        ins = (along >= 0.0) & (along <= L2) & (across <= h)
        any_in = ins.any(axis=1)
        first_k[a:b] = np.where(any_in, ins.argmax(axis=1), K)
    k_d = np.full(num, K, dtype=np.int64)
    np.minimum.at(k_d, seg, first_k)
    s_d = np.where(k_d < K, k_d.astype(float), np.inf)
    # refine only where the distal's first-hit interval can precede the proximal's contact: bisect
    # the entry of each point that is first inside at that step (the others enter later)
    need = (k_d < K) & (k_d > 0) & (k_d - 1.0 < s_p)
    s_pt_entry = np.full(len(pts), np.inf)
    sel = np.flatnonzero(need[seg] & (first_k == k_d[seg]))
    if len(sel):
        lo = first_k[sel] - 1.0
        hi = first_k[sel].astype(float)
        for _ in range(_BISECTION_STEPS):
            mid = 0.5 * (lo + hi)
            hit = _distal_hits(m, pts, mid, sel)
            hi = np.where(hit, mid, hi)
            lo = np.where(hit, lo, mid)
        s_pt_entry[sel] = hi
        s_d = np.where(need, _segment_min(s_pt_entry, seg, num), s_d)
    return s_d


class _Contacts:
    """Finger 0's contacts per candidate and link (0 proximal, 1 distal), filled phase by phase."""

    def __init__(self, num: int, num_points: int) -> None:
        self.mask = np.zeros((num, 2), dtype=bool)
        self.point = np.zeros((num, 2, 2))
        self.normal = np.zeros((num, 2, 2))
        self.along = np.zeros((num, 2))
        self.q = np.zeros((num, 2, 2))
        self.coherence = np.zeros((num, 2))
        #: which object points make each link's patch (for the face-normal cone test)
        self.members = [np.zeros(num_points, dtype=bool), np.zeros(num_points, dtype=bool)]


def _proximal_contact(c: _Contacts, m: ClosingModel, pts: np.ndarray, nrm: np.ndarray, seg: np.ndarray,
                      phi_e: np.ndarray, phi_p: np.ndarray, prox_first: np.ndarray, q_event: np.ndarray) -> None:
    """The proximal contact patch (points entering within PATCH_TOL_MM of the first)."""
    num = len(prox_first)
    j1 = np.array([m.base_x_mm, m.knuckle_mm])
    r1 = np.hypot(pts[:, 0] - j1[0], pts[:, 1] - j1[1])
    member = prox_first[seg] & (phi_e <= phi_p[seg] + PATCH_TOL_MM / np.maximum(r1, 1.0))
    c.members[0] = member
    p, n, coh = _patch(pts, nrm, seg, member, num)
    c.coherence[:, 0] = coh
    c.mask[:, 0] = prox_first
    c.point[:, 0], c.normal[:, 0] = p, n
    d1 = np.stack([np.sin(q_event[:, 0]), np.cos(q_event[:, 0])], axis=1)
    c.along[:, 0] = np.einsum("ci,ci->c", p - j1, d1)
    c.q[:, 0] = q_event


def _distal_first_contact(c: _Contacts, m: ClosingModel, pts: np.ndarray, nrm: np.ndarray, seg: np.ndarray,
                          s_d: np.ndarray, dist_first: np.ndarray, q_event: np.ndarray) -> None:
    """The distal-first contact patch, at the bisection's upper end."""
    num = len(dist_first)
    member = np.zeros(len(pts), dtype=bool)
    sel = np.flatnonzero(dist_first[seg])
    member[sel] = _distal_hits(m, pts, s_d[seg[sel]], sel)
    c.members[1] = member
    p, n, coh = _patch(pts, nrm, seg, member, num)
    c.coherence[:, 1] = np.where(dist_first, coh, 0.0)
    c.mask[:, 1] = dist_first
    c.point[:, 1] = np.where(dist_first[:, None], p, 0.0)
    c.normal[:, 1] = np.where(dist_first[:, None], n, 0.0)
    j2e = _distal_joint(m, q_event)
    phi2e = q_event[:, 0] + q_event[:, 1]
    d2 = np.stack([np.sin(phi2e), np.cos(phi2e)], axis=1)
    c.along[:, 1] = np.where(dist_first, np.einsum("ci,ci->c", p - j2e, d2), 0.0)
    c.q[:, 1] = np.where(dist_first[:, None], q_event, 0.0)


def _phase_b(c: _Contacts, m: ClosingModel, pts: np.ndarray, nrm: np.ndarray, seg: np.ndarray,
             prox_first: np.ndarray, q_event: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Phase B: the proximal held, the distal turns about the fixed distal joint. Returns the distal
    angle it stops at and whether it met the object."""
    num = len(prox_first)
    j2e = _distal_joint(m, q_event)
    phi2e = q_event[:, 0] + q_event[:, 1]
    q2_end = np.maximum(m.reach_q2(q_event[:, 0]), q_event[:, 1])
    span = q2_end - q_event[:, 1]
    rel_x = pts[:, 0] - j2e[seg, 0]
    rel_z = pts[:, 1] - j2e[seg, 1]
    d_e = _entry_angle(rel_x, rel_z, phi2e[seg], m.distal_mm, m.half_thickness_mm)
    d_e = np.where(prox_first[seg] & (d_e <= span[seg] + 1e-12), d_e, np.inf)
    d_min = _segment_min(d_e, seg, num)
    b_hit = prox_first & np.isfinite(d_min)
    q2_b = np.where(b_hit, q_event[:, 1] + np.where(b_hit, d_min, 0.0), q2_end)
    r2 = np.hypot(rel_x, rel_z)
    member = b_hit[seg] & (d_e <= d_min[seg] + PATCH_TOL_MM / np.maximum(r2, 1.0))
    c.members[1] = c.members[1] | member  # a candidate's distal touches first or in phase B, never both
    p, n, coh = _patch(pts, nrm, seg, member, num)
    c.coherence[:, 1] = np.where(b_hit, coh, c.coherence[:, 1])
    phi2c = q_event[:, 0] + q2_b
    d2c = np.stack([np.sin(phi2c), np.cos(phi2c)], axis=1)
    c.mask[:, 1] |= b_hit
    c.point[:, 1] = np.where(b_hit[:, None], p, c.point[:, 1])
    c.normal[:, 1] = np.where(b_hit[:, None], n, c.normal[:, 1])
    c.along[:, 1] = np.where(b_hit, np.einsum("ci,ci->c", p - j2e, d2c), c.along[:, 1])
    qb = np.stack([q_event[:, 0], q2_b], axis=1)
    c.q[:, 1] = np.where(b_hit[:, None], qb, c.q[:, 1])
    return q2_b, b_hit


def _face_normals(c: _Contacts, m: ClosingModel, nrm: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """The contact normals after the link-face rule.

    A contact on a link's flat inner face pushes along that face's normal, whatever the object's
    shape there (an object's corner against the face has no normal of its own); where the link's
    far corner meets a smooth stretch of the outline, the outline's normal sets the direction.
    Near the far end (END_ZONE_MM) the face normal is kept only when it lies within the spread
    of the patch's outline normals (an object corner, or the outline tangent to the face).
    """
    num = len(c.mask)
    lengths = np.array([m.proximal_mm, m.distal_mm])
    phi_c = np.stack([c.q[:, 0, 0], c.q[:, 1, 0] + c.q[:, 1, 1]], axis=1)  # link angles at contact
    face_n = np.stack([np.cos(phi_c), -np.sin(phi_c)], axis=-1)
    on_face = (c.along > PATCH_TOL_MM) & (c.along < lengths[None, :] - END_ZONE_MM)
    near_end = (c.along >= lengths[None, :] - END_ZONE_MM) & (c.along < lengths[None, :] - PATCH_TOL_MM)
    in_cone = np.stack([_face_normal_in_patch_cone(nrm, seg, mb, face_n[:, k], num)
                        for k, mb in enumerate(c.members)], axis=1)
    # a patch whose outline normals cancel (both faces of a thin wall, a sharp edge) has no
    # direction of its own: the face pushes along its normal there too
    incoherent = c.coherence < MIN_PATCH_COHERENCE
    return np.where((c.mask & (on_face | (near_end & in_cone) | incoherent))[..., None], face_n, c.normal)


def _joint_history(path: np.ndarray, s_event: np.ndarray, q_event: np.ndarray, q_final: np.ndarray,
                   prox_first: np.ndarray, q2_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The joint history: the free path up to the event, then phase B (proximal held); and which
    samples are on the free path."""
    num, K = len(s_event), len(path)
    ks = np.arange(K)
    free_part = np.where((ks[None, :] < s_event[:, None])[..., None], path[None, :, :], q_event[:, None, :])
    free_mask = ks[None, :] < s_event[:, None]
    tb = np.linspace(0.0, 1.0, NUM_PHASE_B_SAMPLES)
    phase_b = np.repeat(q_final[:, None, :], NUM_PHASE_B_SAMPLES, axis=1)
    phase_b[:, :, 0] = q_event[:, None, 0]
    phase_b[:, :, 1] = np.where(prox_first[:, None],
                                q_event[:, None, 1] + tb[None, :] * (q2_b - q_event[:, 1])[:, None],
                                q_event[:, None, 1])
    history = np.concatenate([free_part, q_event[:, None, :], phase_b], axis=1)
    hist_free = np.concatenate([free_mask, np.zeros((num, 1 + NUM_PHASE_B_SAMPLES), dtype=bool)], axis=1)
    return history, hist_free


def _close_finger0(m: ClosingModel, pts: np.ndarray, nrm: np.ndarray, seg: np.ndarray, num: int):
    """Close finger 0 against every candidate's points (flat arrays, seg = candidate index)."""
    K = len(m.path_q_rad)
    phi_e, phi_p, s_p = _proximal_entry(m, pts, seg, num)
    s_d = _distal_entry(m, pts, seg, num, s_p)
    prox_first = np.isfinite(s_p) & (s_p <= s_d)
    dist_first = np.isfinite(s_d) & ~prox_first
    s_event = np.where(prox_first, s_p, np.where(dist_first, s_d, K - 1.0))
    q_event = m.path_at(s_event)

    c = _Contacts(num, len(pts))
    _proximal_contact(c, m, pts, nrm, seg, phi_e, phi_p, prox_first, q_event)
    _distal_first_contact(c, m, pts, nrm, seg, s_d, dist_first, q_event)
    q2_b, b_hit = _phase_b(c, m, pts, nrm, seg, prox_first, q_event)
    q_final = np.where(prox_first[:, None], np.stack([q_event[:, 0], q2_b], axis=1), q_event)
    cnormal = _face_normals(c, m, nrm, seg)
    end = np.where(prox_first, np.where(b_hit, 1, 3), np.where(dist_first, 2, 0))
    history, hist_free = _joint_history(m.path_q_rad, s_event, q_event, q_final, prox_first, q2_b)
    return q_final, c.mask, c.point, cnormal, c.along, c.q, end, history, hist_free


def _initial_overlap(m: ClosingModel, pts: np.ndarray, seg: np.ndarray, num: int) -> np.ndarray:
    """Whether each candidate's outline cuts the palm (z < 0), a knuckle, or a link in the open pose
    (on the open stops: the first sample of the closing path)."""
    h = m.half_thickness_mm
    bx = m.base_x_mm
    x = pts[:, 0]
    z = pts[:, 1]
    bad = z < 0.0
    q_open = np.broadcast_to(m.path_q_rad[0], (2, 2))
    rects = link_rectangles(m, q_open)  # (2 fingers, 2 links, 4, 2)
    for f, side in ((0, 1.0), (1, -1.0)):
        bad |= (np.abs(side * x - bx) <= h) & (z <= m.knuckle_mm)
        for k in range(2):
            c = rects[f, k]
            start, end = 0.5 * (c[0] + c[3]), 0.5 * (c[1] + c[2])
            d = (end - start) / np.linalg.norm(end - start)
            n = np.array([-d[1], d[0]])
            rel = pts - start
            along, across = rel @ d, rel @ n
            bad |= (along >= 0.0) & (along <= np.linalg.norm(end - start)) & (np.abs(across) <= h)
    hit = np.zeros(num, dtype=bool)
    np.logical_or.at(hit, seg, bad)
    return hit


def close_outlines(design: GripperDesign, points_mm: np.ndarray, normals: np.ndarray, seg: np.ndarray,
                   num: int, *, mechanism: str | None = None) -> BatchClosing:
    """Close both fingers against `num` outlines given as flat point arrays.

    Args:
        design: the gripper design.
        points_mm: outline points (N, 2) in the gripper's x-z plane (palm face z = 0).
        normals: inward unit outline normals (N, 2) at those points.
        seg: candidate index (N,) of each point, in 0..num-1.
        num: number of candidates.
        mechanism: override the design's mechanism.
    """
    m = ClosingModel.from_design(design, mechanism)
    pts = np.asarray(points_mm, dtype=float)
    nrm = np.asarray(normals, dtype=float)
    seg = np.asarray(seg, dtype=np.int64)
    mirror = np.array([-1.0, 1.0])
    per = [_close_finger0(m, pts, nrm, seg, num), _close_finger0(m, pts * mirror, nrm * mirror, seg, num)]
    q_final = np.stack([per[0][0], per[1][0]], axis=1)
    mask = np.stack([per[0][1], per[1][1]], axis=1)
    cpoint = np.stack([per[0][2], per[1][2] * mirror], axis=1)
    cnormal = np.stack([per[0][3], per[1][3] * mirror], axis=1)
    calong = np.stack([per[0][4], per[1][4]], axis=1)
    cq = np.stack([per[0][5], per[1][5]], axis=1)
    end = np.stack([per[0][6], per[1][6]], axis=1)
    hist = np.stack([per[0][7], per[1][7]], axis=2)
    hist_free = np.stack([per[0][8], per[1][8]], axis=2)
    overlap = _initial_overlap(m, pts, seg, num)
    collide = _fingers_collide(m, q_final)
    return BatchClosing(q_final, mask, cpoint, cnormal, calong, cq, end, hist, hist_free, overlap, collide)


def link_rectangles(m: ClosingModel, q: np.ndarray) -> np.ndarray:
    """Corners (…, 2 fingers, 2 links, 4, 2) of both fingers' links at joint angles q (…, 2, 2)."""
    return finger_rectangles(q, m.base_x_mm, m.knuckle_mm, m.proximal_mm, m.distal_mm, m.half_thickness_mm)


def _fingers_collide(m: ClosingModel, q_final: np.ndarray) -> np.ndarray:
    """Whether finger 0's links overlap finger 1's at the final angles."""
    return fingers_overlap(link_rectangles(m, q_final))


def _distal_joint(m: ClosingModel, q: np.ndarray) -> np.ndarray:
    """Finger 0's distal joint (…, 2) at angles q (…, 2)."""
    return finger_links(q, FINGER_SIDES[0], m.base_x_mm, m.knuckle_mm, m.proximal_mm, m.distal_mm)[1][0]
