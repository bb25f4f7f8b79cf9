"""qhull's joggle ('QJ', what studio.grasp.quality uses) against its default options on the same grasps.

Prints the time per hull of each, the largest relative volume difference, the largest epsilon
difference and how many force-closure verdicts (origin strictly inside, tolerance
FORCE_CLOSURE_TOL) agree. The grasps are the planner's on library objects, so the figures
describe the hulls the optimiser builds.

    python tests/bench/bench_qhull_options.py                 # 6 objects x 20 grasps
    python tests/bench/bench_qhull_options.py --per-object 60
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from objects.library import get_object
from studio.design import GripperDesign
from studio.grasp.planner import plan_grasps
from studio.grasp.quality import FORCE_CLOSURE_TOL, QHULL_OPTIONS, contact_wrenches

OBJECTS = ("pet_bottle_500ml_empty", "mug", "tennis_ball", "soda_can_empty", "mustard_bottle", "cracker_box")


def _wrench_sets(per_object: int) -> list[np.ndarray]:
    out = []
    for name in OBJECTS:
        obj = get_object(name)
        for g in plan_grasps(GripperDesign(), obj, num_grasps=per_object, seed=0):
            if g.num_contacts >= 3:
                com = np.asarray(getattr(obj, "center_of_mass_mm", obj.mesh.center_mass), dtype=float)
                radius = float(np.max(np.linalg.norm(obj.mesh.vertices - com, axis=1)))
                out.append(contact_wrenches(g.contact_points_mm, g.contact_normals, g.friction_ratio, com, radius))
    return out


def _hulls(sets: list[np.ndarray], options: str | None) -> tuple[float, list[tuple[float, float] | None]]:
    t0 = time.perf_counter()
    res: list[tuple[float, float] | None] = []
    for w in sets:
        try:
            h = ConvexHull(w, qhull_options=options)
            res.append((float(h.volume), float(h.equations[:, -1].max())))
        except QhullError:
            res.append(None)
    return (time.perf_counter() - t0) / max(len(sets), 1), res


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-object", type=int, default=20)
    args = parser.parse_args()
    sets = _wrench_sets(args.per_object)
    t_j, joggle = _hulls(sets, QHULL_OPTIONS)
    t_d, default = _hulls(sets, None)
    pairs = [(a, b) for a, b in zip(joggle, default, strict=True) if a is not None and b is not None]
    dv = max((abs(a[0] - b[0]) / max(b[0], 1e-300) for a, b in pairs if b[0] > 1e-9), default=0.0)
    de = max((abs(max(-a[1], 0.0) - max(-b[1], 0.0)) for a, b in pairs), default=0.0)
    agree = sum((a[1] < -FORCE_CLOSURE_TOL) == (b[1] < -FORCE_CLOSURE_TOL) for a, b in pairs)
    print(f"{len(sets)} grasps with 3+ contacts; qhull failed: {joggle.count(None)} ('{QHULL_OPTIONS}'), "
          f"{default.count(None)} (default)")
    print(f"time per hull: {t_j * 1e3:.2f} ms ('{QHULL_OPTIONS}') vs {t_d * 1e3:.2f} ms (default), "
          f"{t_d / max(t_j, 1e-12):.2f}x")
    print(f"largest relative volume difference {dv:.1e}, largest epsilon difference {de:.1e}")
    print(f"force-closure verdicts agree on {agree} of {len(pairs)}")


if __name__ == "__main__":
    main()
