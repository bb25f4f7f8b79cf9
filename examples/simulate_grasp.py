"""Simulate a grasp: the motor closes the fingers on an object in pybullet, then (optionally) lifts it.

    python examples/simulate_grasp.py                                  # close on a tennis ball
    python examples/simulate_grasp.py --object mug --trial lift --out mug.npz

Prints the outcome (held / ejected / missed / dropped ...) with its reason and the trial's figures;
--out saves the trajectory, which `studio serve` can replay.
"""

from __future__ import annotations

import argparse

from studio import api


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="tennis_ball", choices=api.object_names())
    parser.add_argument("--trial", default="close", choices=api.TRIALS)
    parser.add_argument("--mechanism", default="movable_pulley", choices=api.MECHANISMS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="save the trajectory (.npz)")
    args = parser.parse_args(argv)

    design = api.GripperDesign(mechanism=args.mechanism)
    traj = api.run_trial(design, api.get_object(args.object), args.trial, seed=args.seed)
    print(f"{args.trial} {args.object} with {args.mechanism}: {traj.outcome} ({traj.reason})")
    for name, value in traj.metrics.items():
        print(f"  {name} = {value:.4g}")
    q_end = traj.q_rad[-1]
    print(f"  final joint angles [deg]: {[round(float(v), 1) for v in q_end.reshape(-1) * 57.29577951308232]}")
    if args.out:
        print(f"saved {traj.save(args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
