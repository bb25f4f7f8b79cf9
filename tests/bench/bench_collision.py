"""Benchmark: pybullet with primitive collision boxes on the links against the CAD convex hulls.

Run: `python tests/bench/bench_collision.py [--objects a,b] [--mechanisms m,n] [--trial close|lift]`.
Not collected by pytest. Each trial runs twice in pybullet from the same start (seed 0, default
design): the gripper URDF as exported (one convex hull per CAD piece) and the same URDF with every
collision hull replaced by its oriented bounding box (`studio.sim.primitive_collision`). Prints
the CPU time of each, their ratio, and whether the verdicts agree. The primitive URDF is swapped
in for the experiment only (`studio.sim.world.gripper_urdf` patched here); the trials do not offer it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from objects.library import get_object
from studio.design import GripperDesign
from studio.sim import world as sim_world
from studio.sim.primitive_collision import primitive_urdf
from studio.sim.trial import run_trial

OBJECTS = "pet_bottle_500ml_empty,tennis_ball,golf_ball,mug,foam_brick,tomato_soup_can"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--objects", default=OBJECTS)
    ap.add_argument("--mechanisms", default="movable_pulley,sequential")
    ap.add_argument("--trial", choices=("close", "lift"), default="close")
    args = ap.parse_args()
    design = GripperDesign()
    meshes = sim_world.gripper_urdf
    boxes = primitive_urdf(meshes(design))
    shapes = {"hulls": meshes, "boxes": lambda d, resolution="draft": boxes}
    cpu: dict[str, list[float]] = {k: [] for k in shapes}
    agree = 0
    rows = []
    for name in args.objects.split(","):
        for mech in args.mechanisms.split(","):
            out = {}
            for shape, urdf_fn in shapes.items():
                sim_world.gripper_urdf = urdf_fn  # type: ignore[assignment]
                c = time.process_time()
                traj = run_trial(design, get_object(name), args.trial, mechanism=mech)
                cpu[shape].append(time.process_time() - c)
                out[shape] = traj
            sim_world.gripper_urdf = meshes  # type: ignore[assignment]
            same = out["hulls"].outcome == out["boxes"].outcome
            agree += same
            sq = [out[s].metrics.get("squeeze_n_finger_0", 0.0) + out[s].metrics.get("squeeze_n_finger_1", 0.0)
                  for s in shapes]
            rows.append(f"  {name:24s} {mech:15s} hulls {out['hulls'].outcome:9s} boxes {out['boxes'].outcome:9s} "
                        f"squeeze {sq[0]:5.1f} / {sq[1]:5.1f} N  cpu {cpu['hulls'][-1]:.2f} / {cpu['boxes'][-1]:.2f} s"
                        + ("" if same else "  <- differs"))
    n = len(rows)
    print(f"{args.trial} trials in pybullet, CAD hulls vs primitive boxes (machine load {os.getloadavg()[0]:.1f}):")
    print("\n".join(rows))
    mh, mb = statistics.median(cpu["hulls"]), statistics.median(cpu["boxes"])
    print(f"  verdicts agree in {agree} of {n}; median CPU per trial: hulls {mh:.2f} s, boxes {mb:.2f} s "
          f"(boxes {mh / mb:.2f}x as fast); total {sum(cpu['hulls']):.1f} / {sum(cpu['boxes']):.1f} s")


if __name__ == "__main__":
    main()
