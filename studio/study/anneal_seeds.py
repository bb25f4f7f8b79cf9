"""The annealing over several seeds: how far its optimum spreads, and Q of the paper's design beside it.

Each seed is a `studio optimise` run (`studio.optimise.anneal`, then `analyse_pool` of its best design) in
OUT/seed_<S>/ with the files `studio optimise --out` writes (result.json, history.csv, best_design.toml,
pool_analysis.json). A seed folder holding result.json is finished and read, not rerun, so a folder made by
`studio optimise --seed S --out OUT/seed_S` is used as is; its pool_analysis.json is optional (the three
pulley-ratio readings are then missing for that seed). Q of the paper's 34.2 / 58.4 / 44.4 mm design
(§IV) is computed with each seed's planner seed (the same grasp draws the annealing scored) and kept in
the summary folder, so a folder of seeds can be read without writing into it.
"""

from __future__ import annotations

import io
import json
import math
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from studio.design import GripperDesign
from studio.engine import Runner, make_runner
from studio.files import write_atomic
from studio.jsonable import finite_or_none
from studio.optimise import (
    PAPER_ITERATIONS,
    PAPER_LENGTHS_MM,
    PAPER_PULLEY_RATIO,
    GraspPoolObjective,
    OptimiseError,
    analyse_pool,
    anneal,
    score_design,
)

#: The three pulley-ratio readings of a pool analysis: key in pool_analysis.json -> what it measures.
READINGS: dict[str, str] = {
    "regression": "free motion (no contact, no joint at a stop): returns the springs' (r2·k1)/(r1·k2)",
    "regression_with_stops": "free motion with the preload-onset and stop phases kept",
    "contact_regression": "final angles of the fingers touching with both links (depends on the objects)",
}
LINK_FIELDS = tuple(PAPER_LENGTHS_MM)
MIN_SEEDS = 5
QUICK_ITERATIONS, QUICK_PER_OBJECT = 5, 2


def paper_design(base: GripperDesign | None = None) -> GripperDesign:
    """The design with the paper's optimum link lengths (§IV)."""
    return (base or GripperDesign()).replace(**PAPER_LENGTHS_MM)


def spread(values: Sequence[float]) -> dict[str, float]:
    """median, min, max of the finite values (NaN when none)."""
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return {"median": math.nan, "min": math.nan, "max": math.nan, "n": 0}
    return {"median": statistics.median(v), "min": min(v), "max": max(v), "n": len(v)}


@dataclass
class AnnealSeeds:
    """Every finished seed's result (and pool analysis), the paper design's Q per seed, and the spread."""

    seeds: dict[int, dict[str, Any]]  # seed -> {"result": result.json, "pool": pool_analysis.json or None}
    paper_q: dict[int, float]
    out_dir: Path
    ran: list[int] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        res = [s["result"] for s in self.seeds.values()]
        out: dict[str, Any] = {
            "seeds": sorted(self.seeds), "ran": self.ran,
            "budgets": sorted({(r["iterations"], r["objective"].get("per_object")) for r in res}),
            "best_mm": {f: spread([r["best_mm"][r["fields"].index(f)] for r in res]) for f in LINK_FIELDS},
            "paper_mm": dict(PAPER_LENGTHS_MM),
            "best_quality": spread([r["best_quality"] for r in res]),
            "paper_quality": spread(list(self.paper_q.values())),
            "paper_quality_by_seed": {str(k): v for k, v in sorted(self.paper_q.items())},
            "per_seed": {str(s): {"best_mm": d["result"]["best_mm"], "best_quality": d["result"]["best_quality"],
                                  "paper_quality": self.paper_q.get(s, math.nan)}
                         for s, d in sorted(self.seeds.items())},
            "paper_pulley_ratio": PAPER_PULLEY_RATIO,
        }
        pools = [s["pool"] for s in self.seeds.values() if s.get("pool")]
        out["readings"] = {k: {"what": what, "ratio": spread([p[k]["ratio"] for p in pools]),
                               "r_squared": spread([p[k]["r_squared"] for p in pools])}
                           for k, what in READINGS.items()}
        out["free_closing_ratio"] = spread([p["free_closing_ratio"] for p in pools])
        out["pulley_ratio_r1_over_r2"] = spread([p["pulley_ratio_r1_over_r2"] for p in pools])
        out["pool_grasps"] = spread([p["num_grasps"] for p in pools])
        return out


def _read_json(path: Path) -> dict[str, Any] | None:
    return dict(json.loads(path.read_text(encoding="utf-8"))) if path.is_file() else None


def read_seed_dir(path: Path) -> dict[str, Any] | None:
    """A finished seed folder's result.json and pool_analysis.json (None: not finished)."""
    result = _read_json(path / "result.json")
    return None if result is None else {"result": result, "pool": _read_json(path / "pool_analysis.json")}


def _run_seed(seed: int, out: Path, iterations: int, per_object: int, objects: str, runner: Runner) -> None:
    result = anneal(GripperDesign(), objects, iterations, seed, runner, per_object=per_object)
    analysis = analyse_pool(result.best_design, objects, per_object, seed, runner)
    write_atomic(out / "pool_analysis.json", json.dumps(analysis.to_dict(), indent=2, default=str) + "\n")
    result.save(out)  # result.json last: its presence marks the seed finished


def _paper_q(seed: int, per_object: int, objects: Sequence[str], summary_dir: Path, runner: Runner) -> float:
    path = summary_dir / f"paper_q_seed_{seed}.json"
    key = {"seed": seed, "per_object": per_object, "objects": list(objects)}
    found = _read_json(path)
    if found is not None and found.get("key") == key:
        return float(found["quality"])
    q = score_design(GraspPoolObjective(list(objects), per_object, seed), paper_design(), runner).quality
    write_atomic(path, json.dumps({"key": key, "quality": q}) + "\n")
    return q


def run_anneal_seeds(out_dir: str | Path, *, seeds: int = MIN_SEEDS, iterations: int = PAPER_ITERATIONS,
                     per_object: int = 42, objects: str = "all", workers: int | None = None,
                     scheduler: str | None = None, summary_dir: str | Path | None = None,
                     progress: Callable[[int, int], None] | None = None) -> AnnealSeeds:
    """Anneal seeds 0..seeds-1 into OUT/seed_<S>/ (finished ones are read), then Q of the paper's design.

    Raises:
        OptimiseError: fewer than MIN_SEEDS seeds, or a finished seed folder made with another budget.
    """
    if seeds < MIN_SEEDS:
        raise OptimiseError(f"seeds={seeds} is not allowed; allowed: {MIN_SEEDS} or more (a spread needs them)")
    out = Path(out_dir)
    summary = Path(summary_dir) if summary_dir is not None else out
    found: dict[int, dict[str, Any]] = {}
    ran: list[int] = []
    with make_runner(workers=workers, scheduler=scheduler) as runner:
        for s in range(seeds):
            seed_dir = out / f"seed_{s}"
            data = read_seed_dir(seed_dir)
            if data is None:
                _run_seed(s, seed_dir, iterations, per_object, objects, runner)
                data = read_seed_dir(seed_dir)
                ran.append(s)
            assert data is not None
            r = data["result"]
            if (r["iterations"], r["objective"].get("per_object")) != (iterations, per_object):
                raise OptimiseError(f"{seed_dir}: iterations={r['iterations']}, per_object="
                                    f"{r['objective'].get('per_object')}; allowed: the requested {iterations} and "
                                    f"{per_object} (give those, or another --out)")
            found[s] = data
            if progress is not None:
                progress(s + 1, seeds)
        seeds_found = AnnealSeeds(found, {}, out, ran)
        add_paper_q(seeds_found, summary, runner)
    return save_summary(seeds_found, summary)


def add_paper_q(seeds: AnnealSeeds, summary_dir: str | Path, runner: Runner) -> AnnealSeeds:
    """Q of the paper's design with each seed's planner seed and grasp budget (kept in `summary_dir`)."""
    for s, d in seeds.seeds.items():
        obj = d["result"]["objective"]
        seeds.paper_q[s] = _paper_q(s, int(obj["per_object"]), obj["objects"], Path(summary_dir), runner)
    return seeds


def load_anneal_seeds(out_dir: str | Path, summary_dir: str | Path | None = None) -> AnnealSeeds:
    """Every finished seed folder under `out_dir` and the paper design's Q already computed (no running)."""
    out = Path(out_dir)
    summary = Path(summary_dir) if summary_dir is not None else out
    found = {}
    for p in sorted(out.glob("seed_*")):
        data = read_seed_dir(p) if p.is_dir() and p.name[5:].isdigit() else None
        if data is not None:
            found[int(p.name[5:])] = data
    paper_q = {}
    for s in found:
        q = _read_json(summary / f"paper_q_seed_{s}.json")
        if q is not None:
            paper_q[s] = float(q["quality"])
    return AnnealSeeds(found, paper_q, out)


def spread_png(seeds: AnnealSeeds) -> bytes:
    """Each seed's optimum link lengths and Q beside the paper's design."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.8), dpi=100)
    ax, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    names = [f.replace("_length_mm", "") for f in LINK_FIELDS]
    for s, d in sorted(seeds.seeds.items()):
        r = d["result"]
        ax.plot(names, [r["best_mm"][r["fields"].index(f)] for f in LINK_FIELDS], "o-", alpha=0.7, label=f"seed {s}")
    ax.plot(names, [PAPER_LENGTHS_MM[f] for f in LINK_FIELDS], "k*--", ms=12, label="paper")
    ax.set_ylabel("optimum length [mm]")
    ax.legend(fontsize=7)
    ks = sorted(seeds.seeds)
    ax2.bar([k - 0.2 for k in ks], [seeds.seeds[k]["result"]["best_quality"] for k in ks], 0.4, label="our optimum")
    ax2.bar([k + 0.2 for k in ks], [seeds.paper_q.get(k, math.nan) for k in ks], 0.4, label="paper's design")
    ax2.set_xlabel("seed")
    ax2.set_ylabel("Q")
    ax2.legend(fontsize=7)
    fig.suptitle("simulated annealing over seeds: optimum and Q", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def save_summary(seeds: AnnealSeeds, summary_dir: str | Path) -> AnnealSeeds:
    """anneal_summary.json and anneal_spread.png into `summary_dir`."""
    d = Path(summary_dir)
    write_atomic(d / "anneal_summary.json", json.dumps(finite_or_none(seeds.summary()), indent=1) + "\n")
    if seeds.seeds:
        write_atomic(d / "anneal_spread.png", spread_png(seeds))
    return seeds

