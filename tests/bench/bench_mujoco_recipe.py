"""Benchmark: faster MuJoCo recipes against the shipped one, on verdicts and on speed.

Run:
    studio plan --per-object 1 --out pool1.npz
    studio compare --engine both --grasp pool1.npz:all --trial lift --verify --json > xc.json
    python tests/bench/bench_mujoco_recipe.py --pool pool1.npz --against xc.json [--variants recipe,dt3,...]

Not collected by pytest. Each variant changes one thing of the recipe:

- `recipe`: the shipped recipe (`cad.mjcf.Recipe`);
- `dt3`, `dt4`: a 3 ms or 4 ms step (the limit time constant kept at ≥ 2 steps);
- `no-multiccd`: one contact per pair of convex pieces (MuJoCo's `mjDSBL_MULTICCD`);
- `hulls64`: the object's convex pieces thinned to 64 vertices instead of 256.

For each variant, a fresh process runs the MuJoCo side of the planned-grasp cross-check
(`studio compare --engine mujoco --grasp POOL:all --trial lift --verify`) with the variant set on
its models, and the verdicts are compared with the pybullet rows of `--against`: the same
pybullet trials for every variant, so only MuJoCo changes. It prints, per variant, how many
verdicts agree with pybullet (class, and carried through the lift or not), how many are the
shipped recipe's, how many change at half step, how many diverged, and the CPU time of its
trials (each one at the variant's step and again at half step). Then `--rounds` rounds of the
bench trial of `bench_sim.py` (a 2 s close+lift of the lying empty PET bottle), one fresh
process per variant and round, alternating variants, with MuJoCo's own step timer beside the
wall time: the machine is shared, so the medians and the ratios to `recipe` say more than any
one figure.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

VARIANTS = ("recipe", "dt3", "dt4", "no-multiccd", "hulls64")


def apply_variant(name: str) -> float | None:
    """Set one variant in this process (before any scene is built); returns its step [s] or None."""
    import mujoco

    import studio.sim.layout as layout
    import studio.sim.mujoco_scene as mj_scene
    import studio.sim.trial as trial

    if name not in VARIANTS:
        raise SystemExit(f"variant {name!r} is unknown; choose from {', '.join(VARIANTS)}")
    step = {"dt3": 0.003, "dt4": 0.004}.get(name)
    if step is not None:
        trial.DEFAULT_RECIPE = dataclasses.replace(trial.DEFAULT_RECIPE, timestep_s=step,
                                                   limit_timeconst_s=max(trial.DEFAULT_RECIPE.limit_timeconst_s,
                                                                         2 * step))
    if name == "hulls64":
        layout.MAX_HULL_VERTICES = 64
    if name == "no-multiccd":
        compiled = mj_scene._compiled

        def without_multiccd(files: dict[str, bytes], xml: str) -> Any:
            model = compiled(files, xml)
            model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_MULTICCD)
            return model

        mj_scene._compiled = without_multiccd
    return step


def child_verdicts(variant: str, pool: str) -> None:
    """The MuJoCo side of the planned-grasp cross-check with one variant; prints its JSON and CPU."""
    apply_variant(variant)
    from studio.cli import main

    out = io.StringIO()
    c0 = time.process_time()
    with contextlib.redirect_stdout(out):
        code = main(["compare", "--engine", "mujoco", "--grasp", f"{pool}:all", "--trial", "lift", "--verify",
                     "--workers", "1", "--json"])
    if code:
        raise SystemExit(f"compare failed for variant {variant}")
    rows = json.loads(out.getvalue())["rows"]
    print(json.dumps({"cpu_s": time.process_time() - c0, "rows": rows}))


def child_speed(variant: str) -> None:
    """One bench trial (`bench_sim.one_mujoco_round`) with one variant; prints wall, CPU and MuJoCo's timers."""
    step = apply_variant(variant)
    import mujoco
    from bench_sim import one_mujoco_round

    from cad.mjcf import DEFAULT_RECIPE
    from objects.library import get_object
    from studio.design import GripperDesign

    design, obj = GripperDesign(), get_object("pet_bottle_500ml_empty")
    dt = step or DEFAULT_RECIPE.timestep_s
    one_mujoco_round(design, obj, 0.2, dt)  # warm the caches: MJCF files, object hulls
    made: list[Any] = []
    _, wall, cpu, steps = one_mujoco_round(design, obj, 2.0, dt, scenes=made)
    timer = made[-1].data.timer
    ms = {k: timer[int(getattr(mujoco.mjtTimer, f"mjTIMER_{k.upper()}"))].duration * 1e3
          for k in ("step", "pos_collision", "constraint")}
    print(json.dumps({"wall_ms": wall * 1e3, "cpu_ms": cpu * 1e3, "steps": steps, **ms}))


def _run_child(args: list[str]) -> dict[str, Any]:
    done = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True, check=False)
    if done.returncode:
        raise SystemExit(f"{' '.join(args)}: {done.stderr.strip().splitlines()[-1:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _key(row: dict[str, Any]) -> tuple[str, str, int]:
    return str(row["object"]), str(row["mechanism"]), int(row["seed"])


def verdict_table(variants: list[str], pool: str, against: str) -> None:
    from studio.sim.crosscheck import CARRIED, half_step_verdict, verdict

    ref = json.loads(Path(against).read_text())["rows"]
    pybullet = {_key(r): verdict(r) for r in ref if r["engine"] == "pybullet"}
    shipped: dict[tuple[str, str, int], str] | None = None
    print(f"MuJoCo side of the cross-check on {pool}, against the pybullet verdicts of {against}")
    print(f"  {'variant':12s} {'agree':>9s} {'carried':>9s} {'=recipe':>8s} {'flip @dt/2':>10s} "
          f"{'diverged':>8s} {'CPU s':>7s}")
    for v in variants:
        got = _run_child(["--child-verdicts", v, "--pool", pool])
        rows = {_key(r): r for r in got["rows"]}
        out = {k: verdict(r) for k, r in rows.items()}
        if v == "recipe":
            shipped = out
        n = len(out)
        agree = sum(out[k] == pybullet[k] for k in out)
        carried = sum((out[k] in CARRIED) == (pybullet[k] in CARRIED) for k in out)
        flips = sum(verdict(r) != half_step_verdict(r) for r in rows.values())
        diverged = sum(1 for o in out.values() if o == "diverged")
        same = "-" if shipped is None else str(sum(out[k] == shipped[k] for k in out))
        print(f"  {v:12s} {agree:3d} of {n:<3d} {carried:3d} of {n:<3d} {same:>8s} {flips:10d} {diverged:8d} "
              f"{got['cpu_s']:7.1f}", flush=True)


def speed_table(variants: list[str], rounds: int) -> None:
    runs: dict[str, list[dict[str, float]]] = {v: [] for v in variants}
    for _ in range(rounds):
        for v in variants:
            runs[v].append(_run_child(["--child-speed", v]))
    print(f"2 s close+lift of the lying empty PET bottle, {rounds} alternated rounds (medians; fresh process each)")
    base = statistics.median(r["wall_ms"] for r in runs[variants[0]])
    for v in variants:
        med = {k: statistics.median(r[k] for r in runs[v]) for k in ("wall_ms", "cpu_ms", "step", "pos_collision",
                                                                     "constraint")}
        print(f"  {v:12s} wall {med['wall_ms']:6.1f} ms ({base / med['wall_ms']:.2f}x of {variants[0]}), "
              f"CPU {med['cpu_ms']:6.1f} ms, mj_step {med['step']:5.1f} ms (collision {med['pos_collision']:.1f}, "
              f"constraint {med['constraint']:.1f}), {int(runs[v][-1]['steps'])} steps")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pool", help="a saved pool (`studio plan --per-object 1 --out POOL.npz`)")
    ap.add_argument("--against", help="`studio compare --engine both --grasp POOL:all --trial lift --verify --json`")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"from {', '.join(VARIANTS)}")
    ap.add_argument("--rounds", type=int, default=5, help="speed rounds per variant")
    ap.add_argument("--child-verdicts", help=argparse.SUPPRESS)
    ap.add_argument("--child-speed", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child_verdicts:
        return child_verdicts(args.child_verdicts, args.pool)
    if args.child_speed:
        return child_speed(args.child_speed)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    if args.pool and args.against:
        verdict_table(variants, args.pool, args.against)
    else:
        print("(no --pool and --against: the verdict table is skipped)")
    if args.rounds > 0:
        speed_table(variants, args.rounds)


if __name__ == "__main__":
    main()
