"""Benchmark of the grasp stage: quality alone, and planning plus quality, on the object library.

Run: `python tests/bench/bench_grasp.py [--per-object N] [--repeats R]`. Prints grasps per second and
seconds per pool; the target is the quality of a 760-grasp pool in <= 1.0 s on this 2-core machine.
Timings on a shared VM vary by tens of percent from run to run: the median of the repeats is shown.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from objects.library import object_names
from studio.design import GripperDesign
from studio.grasp.closing import _model_cached
from studio.grasp.pool import build_pool
from studio.grasp.quality import evaluate_padded

PAPER_POOL = 760


CPU_TIMES: list[tuple[str, float, float]] = []


def _timed(fn, repeats: int, label: str = "") -> tuple[float, object]:
    """Median wall time of `repeats` calls; the process CPU time is kept too (less sensitive to a
    busy machine: other processes take wall time, not this process's CPU time)."""
    times, cpu, out = [], [], None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    if label:
        CPU_TIMES.append((label, statistics.median(times), statistics.median(cpu)))
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--per-object", type=int, default=42)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    names = object_names()
    design = GripperDesign()
    print(f"load average (1, 5, 15 min): {os.getloadavg()} on {os.cpu_count()} cores")

    t = time.perf_counter()
    pool = build_pool(design, names, args.per_object, seed=0)
    cold = time.perf_counter() - t
    print(f"pool: {len(pool)} grasps on {len(names)} objects, contacts {pool.contact_link_counts()}")
    print(f"plan + quality, cold (slicing, closing model, object meshes): {cold:.2f} s")

    warm, p2 = _timed(lambda: build_pool(design, names, args.per_object, seed=1), args.repeats, "plan+quality warm")
    print(f"plan + quality, same design, new seed: {warm:.2f} s for {len(p2)} grasps "
          f"= {len(p2) / warm:.0f} grasps/s")

    designs = [design.replace(knuckle_length_mm=30.0 + i, proximal_length_mm=50.0 + 3 * i,
                              distal_length_mm=30.0 + 2 * i) for i in range(args.repeats)]
    times, cpus, counts = [], [], []
    for d in designs:
        _model_cached.cache_clear()
        t, c = time.perf_counter(), time.process_time()
        p = build_pool(d, names, args.per_object, seed=0)
        times.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        counts.append(len(p))
    new = statistics.median(times)
    CPU_TIMES.append(("plan+quality new design", new, statistics.median(cpus)))
    print(f"plan + quality, new link lengths (the optimiser's case): {new:.2f} s per pool "
          f"({statistics.median(counts):.0f} grasps) -> 200 iterations ~ {200 * new / 60:.1f} min on one core")

    # quality alone on a 760-grasp pool (the library pool's contact sets, cycled to 760)
    idx = np.arange(PAPER_POOL) % len(pool)
    pts, nrm, cnt = pool.contact_points_mm[idx], pool.contact_normals[idx], pool.num_contacts[idx]
    from objects.library import get_object

    centres = np.array([get_object(pool.object_names[i]).center_of_mass_mm for i in pool.object_index[idx]])
    radii = np.array([float(np.linalg.norm(get_object(pool.object_names[i]).mesh.vertices
                                           - get_object(pool.object_names[i]).center_of_mass_mm, axis=1).max())
                      for i in pool.object_index[idx]])
    mu = pool.friction_ratio[idx]
    q_time, q = _timed(lambda: evaluate_padded(pts, nrm, cnt, mu, centres, radii), args.repeats,
                       f"quality of {PAPER_POOL}")
    assert np.allclose(q.volume, pool.volume[idx])
    print(f"quality alone, {PAPER_POOL}-grasp pool: {q_time:.3f} s = {PAPER_POOL / q_time:.0f} grasps/s "
          f"(target <= 1.0 s) {'OK' if q_time <= 1.0 else 'OVER TARGET'}")
    # the same hulls with bare scipy (no rank checks, no reasons): the floor on this machine now
    from scipy.spatial import ConvexHull

    from studio.grasp.quality import contact_wrenches

    full = np.flatnonzero(q.rank == 6)
    sets = [contact_wrenches(pts[i, :cnt[i]], nrm[i, :cnt[i]], mu[i], centres[i], radii[i]) for i in full]
    raw, _ = _timed(lambda: [ConvexHull(w, qhull_options="QJ").volume for w in sets], args.repeats, "bare qhull")
    print(f"  bare qhull on its {len(sets)} full-rank wrench sets: {raw:.3f} s "
          f"(overhead of rank checks, degenerate cases and reasons: {q_time - raw:+.3f} s)")
    # the hard case: only the pool's 3- and 4-contact grasps (full-rank hulls), cycled to 760
    many = np.flatnonzero(cnt >= 3)
    if len(many):
        hard = many[np.arange(PAPER_POOL) % len(many)]
        h_time, hq = _timed(lambda: evaluate_padded(pts[hard], nrm[hard], cnt[hard], mu[hard], centres[hard],
                                                    radii[hard]), args.repeats, f"{PAPER_POOL} of 3-4 contacts")
        print(f"quality alone, {PAPER_POOL} grasps of 3-4 contacts only ({int((hq.rank == 6).sum())} full-rank): "
              f"{h_time:.3f} s = {PAPER_POOL / h_time:.0f} grasps/s (target <= 1.0 s) "
              f"{'OK' if h_time <= 1.0 else 'OVER TARGET'}")
        import studio.grasp.quality as quality_module

        threshold = quality_module.THREADED_MIN_HULLS
        quality_module.THREADED_MIN_HULLS = 10**9  # the same call on one thread, for the ratio
        try:
            one, _ = _timed(lambda: evaluate_padded(pts[hard], nrm[hard], cnt[hard], mu[hard], centres[hard],
                                                    radii[hard]), args.repeats, f"{PAPER_POOL} of 3-4, 1 thread")
        finally:
            quality_module.THREADED_MIN_HULLS = threshold
        print(f"  the same on one thread: {one:.3f} s (threads: {one / h_time:.2f}x)")
    for k in (2, 3, 4):
        sel = np.flatnonzero(cnt == k)
        if len(sel):
            tk, _ = _timed(lambda s=sel: evaluate_padded(pts[s], nrm[s], cnt[s], mu[s], centres[s], radii[s]), 1)
            print(f"  {k} contacts: {len(sel)} grasps, {1e3 * tk / len(sel):.2f} ms per grasp")
    print("wall vs this process's CPU time (s):")
    for label, wall, cpu in CPU_TIMES:
        print(f"  {label:28s} wall {wall:6.3f}  cpu {cpu:6.3f}")


if __name__ == "__main__":
    main()
