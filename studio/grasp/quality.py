"""Wrench-space grasp quality (paper eq. 14-17; Miller & Allen / GraspIt!): mm, object frame, unit forces.

Point contacts with friction: each contact's friction cone is an 8-sided pyramid of half-angle
atan(μ) with unit normal force; the edge wrench is w = (f, λ·(d × f)) with d the lever arm from
the torque origin (the object's centre of mass) and λ = 1 / max_radius (GraspIt!'s
`maxRadius`, the largest centre-to-vertex distance), so torques are dimensionless like the forces.
The grasp wrench space (GWS) is the convex hull of all edge wrenches (qhull 'QJ', which agrees
with the default options to 1e-9 and is 2.5x faster, docs/quality.md).

Reported per grasp: the hull volume, the epsilon (Ferrari-Canny L1) radius, force closure and a
reason. Conventions, stated once:

* Force closure means the origin lies strictly inside the hull: every facet offset b of
  a·w + b <= 0 (unit a) satisfies max(b) < -FORCE_CLOSURE_TOL.
* epsilon = -max(b), the radius of the largest origin-centred ball in the hull, when force-closed;
  0.0 otherwise (GraspIt! reports -1; 0 keeps sums and means meaningful).
* A degenerate contact set (no, one or two distinct contacts, coincident contacts, μ = 0, or any
  set whose wrenches span fewer than 6 dimensions) has volume 0, epsilon 0, no force closure and
  a reason; qhull is never called for it, so there is neither joggle noise nor an exception.
* Q over a pool (paper eq. 17) sums the volumes of force-closed grasps only: the paper says the
  volume measures quality "subject to the origin of the wrench space lying within the hull", so
  a grasp that is not force-closed contributes 0 (see `pool_quality`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull, QhullError

#: Friction-pyramid sides (paper: m = 8; GraspIt! PointContact).
NUM_FRICTION_EDGES = 8
#: Origin strictly inside the hull: max facet offset below -FORCE_CLOSURE_TOL (docs/quality.md: with this
#: tolerance the 'QJ' and default-option force-closure verdicts agree on all 760 test grasps).
FORCE_CLOSURE_TOL = 1e-9
#: Singular values of the centred wrench matrix below this fraction of the largest count as zero.
RANK_TOL_RATIO = 1e-7
#: A hull volume below this is joggle noise of a flat set, reported as 0.
MIN_VOLUME = 1e-12
#: Contacts closer than this (mm, and normals within this angle's cosine) are the same contact.
COINCIDENT_MM = 1e-6
QHULL_OPTIONS = "QJ"
#: From this many full-rank hulls on, they are built on one thread per available CPU: scipy's
#: qhull releases the GIL while it builds a hull (2 threads on 2 cores: 1.8x on bench_grasp's
#: all-hull 760 pool, both cores free); the results do not depend on it. Below it (the optimiser's per-object
#: pools) threads would only add overhead.
THREADED_MIN_HULLS = 64


@dataclass(frozen=True)
class GraspQuality:
    """Quality of one contact set: GWS volume, epsilon radius, force closure and why."""

    volume: float
    epsilon: float
    force_closure: bool
    reason: str
    num_contacts: int
    rank: int


@dataclass(frozen=True, eq=False)
class GraspQualities:
    """Qualities of many contact sets as arrays (G,), plus one reason string per grasp."""

    volume: np.ndarray
    epsilon: np.ndarray
    force_closure: np.ndarray
    rank: np.ndarray
    num_contacts: np.ndarray
    reasons: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.volume)

    def __getitem__(self, i: int) -> GraspQuality:
        return GraspQuality(float(self.volume[i]), float(self.epsilon[i]), bool(self.force_closure[i]),
                            self.reasons[i], int(self.num_contacts[i]), int(self.rank[i]))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (numpy's cross is slow for small arrays)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def tangent_basis(points_mm: np.ndarray, normals: np.ndarray, center_mm: np.ndarray) -> tuple[np.ndarray,
                                                                                             np.ndarray]:
    """Two unit tangents (N, 3) per contact, orthogonal to the normal and to each other.

    The first tangent follows the contact's lever arm (p - c) projected on the tangent plane, so
    the pyramid turns with the grasp and the metric is invariant to a rigid motion of the whole
    grasp; where the lever arm is (nearly) along the normal, the world axis least aligned with
    the normal is projected instead.
    """
    n = normals / np.sqrt(np.sum(normals * normals, axis=-1, keepdims=True))
    lever = points_mm - center_mm
    proj = lever - np.sum(lever * n, axis=-1, keepdims=True) * n
    proj_len = np.sqrt(np.sum(proj * proj, axis=-1))
    lever_len = np.sqrt(np.sum(lever * lever, axis=-1))
    use_lever = proj_len > 1e-6 * np.maximum(lever_len, 1.0)
    if use_lever.all():
        t1 = proj / proj_len[..., None]
    else:
        axes = np.eye(3)[np.argmin(np.abs(n), axis=-1)]
        fallback = axes - np.sum(axes * n, axis=-1, keepdims=True) * n
        t1 = np.where(use_lever[..., None], proj, fallback)
        t1 = t1 / np.sqrt(np.sum(t1 * t1, axis=-1, keepdims=True))
    return t1, _cross(n, t1)


def contact_wrenches(points_mm: np.ndarray, normals: np.ndarray, mu: float, center_mm: np.ndarray,
                     max_radius_mm: float, num_edges: int = NUM_FRICTION_EDGES) -> np.ndarray:
    """Edge wrenches (num_edges·N, 6) of N point contacts with friction (paper eq. 14-15).

    Args:
        points_mm: contact points (N, 3) in the object frame.
        normals: inward contact normals (N, 3), the direction of the force the finger applies to
            the object; they need not be unit length.
        mu: static friction coefficient (half-angle of the cone is atan(mu)).
        center_mm: torque origin (3,), the object's centre of mass.
        max_radius_mm: the object's largest centre-to-vertex distance; torques are divided by it.
        num_edges: sides of the friction pyramid.

    Returns:
        Rows (f, τ) ordered contact by contact, edge j at angle 2πj/num_edges.
    """
    p = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=float).reshape(-1, 3)
    if len(p) != len(nrm):
        raise ValueError(f"{len(p)} contact points but {len(nrm)} normals")
    if max_radius_mm <= 0:
        raise ValueError(f"max_radius_mm must be positive, got {max_radius_mm}")
    c = np.asarray(center_mm, dtype=float).reshape(3)
    n = nrm / np.sqrt(np.sum(nrm * nrm, axis=1, keepdims=True))
    t1, t2 = tangent_basis(p, n, c)
    cos_t, sin_t = _edge_angles(num_edges)
    f = n[:, None, :] + mu * (cos_t[None, :, None] * t1[:, None, :] + sin_t[None, :, None] * t2[:, None, :])
    tau = _cross(np.broadcast_to((p - c)[:, None, :], f.shape), f) / max_radius_mm
    return np.concatenate([f, tau], axis=2).reshape(-1, 6)


@lru_cache(maxsize=8)
def _edge_angles(num_edges: int) -> tuple[np.ndarray, np.ndarray]:
    theta = 2 * np.pi * np.arange(num_edges) / num_edges
    return np.cos(theta), np.sin(theta)


def _degenerate(num_distinct: int, num_given: int, mu: float, rank: int) -> str:
    if num_distinct == 1:
        return ("one point contact" if num_given == 1 else f"{num_given} coincident contacts (one distinct)") + \
            ": its friction cone spans at most 3 of the 6 wrench dimensions"
    if mu <= 0:
        return (f"frictionless contacts (mu = 0): one wrench each, {num_distinct} distinct contacts span "
                f"only {rank} of 6 dimensions: volume 0")
    if num_distinct == 2:
        prefix = "two point contacts" if num_given == 2 else f"{num_given} contacts at two distinct places"
        return prefix + (" span at most 5 of the 6 wrench dimensions (no resistance to torque about the "
                         "line through them): volume 0")
    return f"the contact wrenches span only {rank} of 6 dimensions: volume 0"


def evaluate_grasp(points_mm: np.ndarray, normals: np.ndarray, mu: float, center_mm: np.ndarray,
                   max_radius_mm: float, *, num_edges: int = NUM_FRICTION_EDGES) -> GraspQuality:
    """Volume, epsilon and force closure of one contact set (conventions in the module docstring).

    Never raises for a geometric degeneracy: those come back as volume 0 with a reason.
    """
    p = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    n = np.asarray(normals, dtype=float).reshape(-1, 3)
    if len(p) != len(n):
        raise ValueError(f"{len(p)} contact points but {len(n)} normals")
    return evaluate_padded(p[None], n[None], np.array([len(p)]), mu, center_mm, max_radius_mm,
                           num_edges=num_edges)[0]


def evaluate_grasps(contact_sets: Sequence[tuple[np.ndarray, np.ndarray]], mu: float | np.ndarray,
                    centers_mm: np.ndarray, max_radii_mm: float | np.ndarray, *,
                    num_edges: int = NUM_FRICTION_EDGES) -> GraspQualities:
    """`evaluate_grasp` over many contact sets; mu, centres (3,)|(G, 3) and radii broadcast per grasp."""
    g = len(contact_sets)
    counts = np.array([len(np.asarray(p).reshape(-1, 3)) for p, _ in contact_sets], dtype=np.int64)
    width = max(int(counts.max()) if g else 0, 1)
    pts = np.zeros((g, width, 3))
    nrm = np.zeros((g, width, 3))
    for i, (p, n) in enumerate(contact_sets):
        k = counts[i]
        pts[i, :k] = np.asarray(p, dtype=float).reshape(-1, 3)
        nrm[i, :k] = np.asarray(n, dtype=float).reshape(-1, 3)
    return evaluate_padded(pts, nrm, counts, mu, centers_mm, max_radii_mm, num_edges=num_edges)


def evaluate_padded(points_mm: np.ndarray, normals: np.ndarray, counts: np.ndarray, mu: float | np.ndarray,
                    centers_mm: np.ndarray, max_radii_mm: float | np.ndarray, *,
                    num_edges: int = NUM_FRICTION_EDGES) -> GraspQualities:
    """Qualities of G padded contact sets: points and normals (G, C, 3), counts (G,) valid rows each.

    Wrenches, distinct-contact counts and ranks are computed for all grasps at once; qhull runs
    only for the full-rank sets.
    """
    pts = np.asarray(points_mm, dtype=float)
    nrm = np.array(normals, dtype=float)
    if pts.shape[1] == 0:  # no contact slots at all: one empty slot keeps the shapes regular
        pts = np.zeros((pts.shape[0], 1, 3))
        nrm = np.zeros((pts.shape[0], 1, 3))
    g, c = pts.shape[:2]
    counts = np.asarray(counts, dtype=np.int64)
    mus = np.broadcast_to(np.asarray(mu, dtype=float), (g,))
    cs = np.broadcast_to(np.asarray(centers_mm, dtype=float), (g, 3))
    rs = np.broadcast_to(np.asarray(max_radii_mm, dtype=float), (g,))
    if np.any(rs <= 0):
        raise ValueError(f"max_radius_mm must be positive, got {rs.min()}")
    valid = np.arange(c)[None, :] < counts[:, None]  # (G, C)
    nrm[~valid] = (0.0, 0.0, 1.0)  # keep the padding finite
    n = nrm / np.sqrt(np.sum(nrm * nrm, axis=-1, keepdims=True))
    # distinct contacts: an earlier valid contact with the same place and normal makes one a repeat
    same = ((np.sqrt(np.sum((pts[:, :, None] - pts[:, None, :]) ** 2, axis=-1)) <= COINCIDENT_MM)
            & (np.sum(n[:, :, None] * n[:, None, :], axis=-1) >= 1.0 - 1e-12)
            & valid[:, :, None] & valid[:, None, :])
    repeat = np.triu(same, k=1).any(axis=1)
    distinct = (valid & ~repeat).sum(axis=1)
    # edge wrenches (G, C, E, 6); frictionless pyramids collapse onto their normals
    t1, t2 = tangent_basis(pts, n, cs[:, None, :])
    cos_t, sin_t = _edge_angles(num_edges)
    m = np.maximum(mus, 0.0)[:, None, None, None]
    f = n[:, :, None, :] + m * (cos_t[None, None, :, None] * t1[:, :, None, :]
                                + sin_t[None, None, :, None] * t2[:, :, None, :])
    lever = np.broadcast_to((pts - cs[:, None, :])[:, :, None, :], f.shape)
    w = np.concatenate([f, _cross(lever, f) / rs[:, None, None, None]], axis=-1)
    # affine rank: centre on the valid rows' mean, padding rows at the mean
    e = num_edges
    row_valid = np.repeat(valid, e, axis=1)  # (G, C·E)
    flat = w.reshape(g, c * e, 6)
    mean = np.sum(np.where(row_valid[..., None], flat, 0.0), axis=1) / np.maximum(counts * e, 1)[:, None]
    centred = np.where(row_valid[..., None], flat - mean[:, None, :], 0.0)
    sv = np.linalg.svd(centred, compute_uv=False) if g else np.zeros((0, 6))
    top = sv[:, :1]
    rank = np.where(top[:, 0] > 0, (sv > RANK_TOL_RATIO * np.maximum(top, 1e-300)).sum(axis=1), 0)
    rank = np.where(counts > 0, rank, 0).astype(np.int64)

    vol = np.zeros(g)
    eps = np.zeros(g)
    fc = np.zeros(g, dtype=bool)
    reasons: list[str] = []
    hulls: list[int] = []
    for i in range(g):
        if counts[i] == 0:
            reasons.append("no contacts")
        elif distinct[i] < 2 or rank[i] < 6:
            reasons.append(_degenerate(int(distinct[i]), int(counts[i]), float(mus[i]), int(rank[i])))
        else:
            reasons.append("")
            hulls.append(i)
    sets = [flat[i][row_valid[i]] for i in hulls]
    threads = _hull_threads(len(sets))
    if threads > 1:
        with ThreadPoolExecutor(threads) as pool:
            results = list(pool.map(_hull_quality, sets))
    else:
        results = [_hull_quality(w) for w in sets]
    for i, (v_i, eps_i, fc_i, reason) in zip(hulls, results, strict=True):
        vol[i], eps[i], fc[i], reasons[i] = v_i, eps_i, fc_i, reason
    return GraspQualities(vol, eps, fc, rank, counts.copy(), tuple(reasons))


def _hull_threads(num_hulls: int) -> int:
    if num_hulls < THREADED_MIN_HULLS:
        return 1
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, num_hulls // (THREADED_MIN_HULLS // 2)))


def _hull_quality(w: np.ndarray) -> tuple[float, float, bool, str]:
    try:
        hull = ConvexHull(w, qhull_options=QHULL_OPTIONS)
    except QhullError as exc:  # pragma: no cover - the rank check should make this unreachable
        return 0.0, 0.0, False, f"qhull failed: {str(exc).splitlines()[0]}"
    volume = float(hull.volume)
    if volume < MIN_VOLUME:
        return 0.0, 0.0, False, f"flat hull (volume {volume:.1e} is joggle noise)"
    max_offset = float(hull.equations[:, -1].max())
    if max_offset < -FORCE_CLOSURE_TOL:
        return volume, -max_offset, True, "force closure"
    return volume, 0.0, False, "not force closure: the origin is not strictly inside the hull"


def pool_quality(volume: np.ndarray, force_closure: np.ndarray) -> float:
    """Paper eq. 17, Q = Σ v_j, counting only force-closed grasps (module docstring)."""
    v = np.asarray(volume, dtype=float)
    return float(np.sum(np.where(np.asarray(force_closure, dtype=bool), v, 0.0)))
