"""The gripper's rigid body (palm and both knuckles) as the planner sees it, from the CAD parts (mm).

Gripper frame (`cad.assembly`): palm face at z = 0, fingers along +z when open, joint axes along y.
The palm, with its motor housings and flange boss behind the face, and the two knuckles bolted
to it never move relative to each other; the planner checks them against the table and the
object as the convex hulls of the printed parts at draft resolution, so what the planner rejects
is what the simulation (which loads the same parts as collision hulls) would hit.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull

from cad.assembly import assemble
from cad.part import build_part
from studio.design import GripperDesign

#: The rigid body's parts, by their instance names in `cad.assembly`.
BODY_INSTANCES: tuple[tuple[str, str], ...] = (("palm", "palm"), ("finger_0_knuckle", "knuckle"),
                                               ("finger_1_knuckle", "knuckle"))


@dataclass(frozen=True)
class BodyEnvelope:
    """Hull vertices (P, 3) of each rigid part in the gripper frame, its facet planes, and its x-z outline."""

    hulls_mm: tuple[np.ndarray, ...]
    #: per part, the hull's facet planes (F, 4): n·x + d <= 0 inside, n unit and outward
    planes_mm: tuple[np.ndarray, ...]
    #: per part, the convex polygon (counter-clockwise, (k, 2)) of its hull projected on x-z
    outlines_xz_mm: tuple[np.ndarray, ...]

    @property
    def points_mm(self) -> np.ndarray:
        return np.concatenate(self.hulls_mm)


@lru_cache(maxsize=64)
def body_envelope(design: GripperDesign) -> BodyEnvelope:
    """The palm and both knuckles of a design (cached per design)."""
    poses = assemble(design, np.zeros((2, 2)))
    hulls, planes, outlines = [], [], []
    for instance, part_name in BODY_INSTANCES:
        part = build_part(design, part_name, "draft")
        v = np.asarray(part.mesh.convex_hull.vertices, dtype=float)
        T = poses[instance]
        v = v @ T[:3, :3].T + T[:3, 3]
        hulls.append(v)
        planes.append(ConvexHull(v).equations)
        xz = v[:, [0, 2]]
        outlines.append(xz[ConvexHull(xz).vertices])  # qhull gives 2-D hull vertices counter-clockwise
    return BodyEnvelope(tuple(hulls), tuple(planes), tuple(outlines))


def points_inside_outlines(points: np.ndarray, outlines: tuple[np.ndarray, ...]) -> np.ndarray:
    """Whether each 2-D point (…, 2) lies strictly inside any of the convex outlines."""
    pts = np.asarray(points, dtype=float)
    inside = np.zeros(pts.shape[:-1], dtype=bool)
    for poly in outlines:
        edge = np.roll(poly, -1, axis=0) - poly
        normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for a counter-clockwise polygon
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        dist = np.einsum("...kj,kj->...k", pts[..., None, :] - poly, normal)
        inside |= (dist < 0.0).all(axis=-1)
    return inside


def points_inside_hulls(points: np.ndarray, planes: tuple[np.ndarray, ...]) -> np.ndarray:
    """Whether each 3-D point (…, 3) lies strictly inside any of the convex hulls (facet planes)."""
    pts = np.asarray(points, dtype=float)
    inside = np.zeros(pts.shape[:-1], dtype=bool)
    for eq in planes:
        inside |= (pts @ eq[:, :3].T + eq[:, 3] < 0.0).all(axis=-1)
    return inside
