"""Plan and score: a grasp pool over a few objects, its wrench-space quality, and one grasp in detail.

    python examples/plan_and_score.py                                   # 5 grasps on 3 objects
    python examples/plan_and_score.py --objects mug,tennis_ball --per-object 20 --out pool.npz

The pool's total quality is what the optimiser maximises (`studio optimise`).
"""

from __future__ import annotations

import argparse

from studio import api


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default="tennis_ball,mug,pet_bottle_500ml_empty")
    parser.add_argument("--per-object", type=int, default=5)
    parser.add_argument("--proximal-length-mm", type=float, default=58.4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="save the pool (.npz)")
    args = parser.parse_args(argv)

    design = api.GripperDesign(proximal_length_mm=args.proximal_length_mm)
    names = [n.strip() for n in args.objects.split(",") if n.strip()]
    pool = api.build_pool(design, names, per_object=args.per_object, seed=args.seed)
    print(f"{len(pool)} grasps on {len(names)} objects, total quality {pool.total_quality():.4g}")
    for row in pool.summary():
        r = row.to_dict()
        print(f"  {r['name']}: {r['num_grasps']} grasps, {r['force_closed_ratio']:.0%} in force closure, "
              f"volume mean {r['volume_mean']:.3g}, quality {r['quality']:.3g}")
    grasps = api.plan_grasps(design, api.get_object(names[0]), num_grasps=1, seed=args.seed)
    if grasps:
        g = grasps[0]
        print(f"first grasp of {names[0]}: volume {g.quality.volume:.3g}, epsilon {g.quality.epsilon:.3g}, "
              f"force closure {g.quality.force_closure}, {g.num_contacts} contacts ({g.quality.reason})")
    if args.out:
        print(f"saved {pool.save(args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
