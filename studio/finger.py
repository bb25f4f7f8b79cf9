"""Finger kinematics in the closing plane and the overlap tests (mm, rad; pure numpy).

The closing plane is the gripper's x-z plane: the palm face is z = 0, the fingers point along
+z when open, finger 0 stands at x = -palm_width/2 and finger 1 at x = +palm_width/2, and both
flex towards x = 0. Links are rectangles of the design's thickness around the line through their
joint axes. `finger_links` is the one forward-kinematics function; `rectangles_overlap` the one
link-against-link test. Used by the closing solver (`studio.grasp.closing`), the preview and
`design show`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.design import GripperDesign

#: x-side of each finger: finger 0 stands at x < 0, finger 1 at x > 0.
FINGER_SIDES = (-1.0, 1.0)
LINKS = ("proximal", "distal")

#: (start, direction, inner normal, length) of one link.
LinkFrame = tuple[np.ndarray, np.ndarray, np.ndarray, float]


def finger_links(q: np.ndarray, side: np.ndarray | float, base_x_mm: np.ndarray | float, knuckle_mm: float,
                 proximal_mm: float, distal_mm: float) -> tuple[LinkFrame, LinkFrame]:
    """Forward kinematics: the proximal and distal links' frames at joint angles q (…, 2).

    `side` (-1 finger 0, +1 finger 1) and `base_x_mm` broadcast against q's leading axes. A link
    at absolute flexion phi points along (-side sin phi, cos phi); its palmar face's normal is
    (-side cos phi, -sin phi).
    """
    q = np.asarray(q, dtype=float)
    side = np.asarray(side, dtype=float)
    phi1, phi2 = q[..., 0], q[..., 0] + q[..., 1]
    shape = np.broadcast_shapes(phi1.shape, side.shape, np.shape(base_x_mm))
    j1 = np.stack([np.broadcast_to(np.asarray(base_x_mm, dtype=float), shape), np.full(shape, float(knuckle_mm))],
                  axis=-1)

    def frame(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = np.stack(np.broadcast_arrays(-side * np.sin(phi), np.cos(phi)), axis=-1)
        n = np.stack(np.broadcast_arrays(-side * np.cos(phi), -np.sin(phi)), axis=-1)
        return d, n

    d1, n1 = frame(phi1)
    d2, n2 = frame(phi2)
    j2 = j1 + proximal_mm * d1
    return (j1, d1, n1, proximal_mm), (j2, d2, n2, distal_mm)


def link_corners(frame: LinkFrame, half_thickness_mm: float) -> np.ndarray:
    """The rectangle (…, 4, 2) of a link frame."""
    start, d, n, length = frame
    end = start + length * d
    h = half_thickness_mm
    return np.stack([start + h * n, end + h * n, end - h * n, start - h * n], axis=-2)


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

    def link_frames(self, q: np.ndarray) -> tuple[LinkFrame, LinkFrame]:
        """(start, direction, inner normal, length) of the proximal and distal links."""
        return finger_links(q, self.side, self.base_x_mm, self.knuckle_mm, self.proximal_mm, self.distal_mm)

    def joints(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Proximal joint, distal joint and fingertip positions for angles q (…, 2)."""
        (j1, _, _, _), (j2, d2, _, l2) = self.link_frames(q)
        return j1, j2, j2 + l2 * d2



def rectangles_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test of convex quadrilaterals a and b (…, 4, 2), vectorised."""
    a, b = np.broadcast_arrays(a, b)
    axes = []
    for poly in (a, b):
        e = np.roll(poly, -1, axis=-2) - poly
        axes.append(np.stack([-e[..., 1], e[..., 0]], axis=-1))
    ax = np.concatenate(axes, axis=-2)  # (…, 8, 2)
    pa = np.einsum("...ki,...ai->...ak", a, ax)
    pb = np.einsum("...ki,...ai->...ak", b, ax)
    separated = (pa.max(axis=-1) < pb.min(axis=-1) - 1e-9) | (pb.max(axis=-1) < pa.min(axis=-1) - 1e-9)
    return np.asarray(~separated.any(axis=-1))


def finger_rectangles(q: np.ndarray, base_x_mm: float, knuckle_mm: float, proximal_mm: float, distal_mm: float,
                      half_thickness_mm: float) -> np.ndarray:
    """Corners (…, 2 fingers, 2 links, 4, 2) of both fingers' links at joint angles q (…, 2, 2).

    `base_x_mm` is finger 1's joint x (finger 0 stands mirrored at -base_x_mm).
    """
    side = np.array(FINGER_SIDES)
    frames = finger_links(q, side, side * abs(base_x_mm), knuckle_mm, proximal_mm, distal_mm)
    return np.stack([link_corners(f, half_thickness_mm) for f in frames], axis=-3)


def fingers_overlap(rects: np.ndarray) -> np.ndarray:
    """Whether finger 0's links overlap finger 1's, from `finger_rectangles` (…, 2, 2, 4, 2)."""
    a = rects[..., 0, :, None, :, :]  # finger 0's links against
    b = rects[..., 1, None, :, :, :]  # finger 1's links
    return np.asarray(rectangles_overlap(a, b).any(axis=(-1, -2)))


def fingers_interfere(design: GripperDesign, q_fingers: np.ndarray) -> bool:
    """Whether finger 0's links overlap finger 1's at angles q (2 fingers, 2 joints) (paper Fig. 8b)."""
    rects = finger_rectangles(q_fingers, design.palm_width_mm / 2, design.knuckle_length_mm,
                              design.proximal_length_mm, design.distal_length_mm, design.link_thickness_mm / 2)
    return bool(fingers_overlap(rects))


def geometries_interfere(g0: FingerGeometry, g1: FingerGeometry, q_fingers: np.ndarray) -> bool:
    """`fingers_interfere` on two finger geometries (e.g. the grasp estimator's grown copy of the design's)."""
    rects = [np.stack([link_corners(f, g.thickness_mm / 2) for f in g.link_frames(np.asarray(q))], axis=-3)
             for g, q in ((g0, q_fingers[0]), (g1, q_fingers[1]))]
    return bool(rectangles_overlap(rects[0][:, None], rects[1][None, :]).any())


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


def circle_outline(radius_mm: float, centre_mm: tuple[float, float], sides: int = 96) -> np.ndarray:
    """A regular polygon of `sides` vertices on a circle (CCW)."""
    t = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    return np.stack([centre_mm[0] + radius_mm * np.cos(t), centre_mm[1] + radius_mm * np.sin(t)], axis=1)
