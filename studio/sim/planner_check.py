"""The planner's contact prediction against pybullet or MuJoCo close trials (SI in the world, mm in the object frame).

For a deterministic sample of planned grasps per object, the gripper is put at the planned pose
in the simulation (no placement jitter) and closed to motor stall on the free object; the
planner's prediction (which links touch, each finger's joint angles when it first touches and at
the end of closing, the object held fixed) is compared with what the physics does.

Frames: the grasps are planned on the object *as the simulation places it* (`start_layout(...)
.placed`, e.g. a bottle laid on its side), so the planner's object frame is the frame of the
simulated object body, and world_T_gripper = world_T_object(layout) @ object_T_gripper (mm -> m).
The palm's URDF link frame is the planner's gripper frame.

Skipped (counted, with a reason): grasps whose gripper would start inside the table or the
object in the simulation (the planner checks the same CAD palm and knuckles, `studio.grasp
.envelope`, so these should not occur beyond the collision hulls' thinning), trials whose physics
diverged, and objects on which the planner found no grasp.
"""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from objects.library import get_object
from studio.design import GripperDesign
from studio.errors import SimulationError
from studio.grasp.planner import Grasp, object_name, plan_grasps
from studio.sim.layout import StartLayout, start_layout
from studio.sim.phases import close_phase
from studio.sim.trajectory import ENGINES
from studio.sim.trial import CONTACT_FORCE_N, SETTLE_S, Scene

#: The four finger links in the order used by every array here (finger-major, proximal first).
LINKS: tuple[str, ...] = tuple(f"finger_{i}_{k}" for i in range(2) for k in ("proximal", "distal"))
#: A gripper starting deeper than this inside the table is skipped.
TABLE_PENETRATION_TOL_M = 1e-4
#: A gripper starting deeper than this inside the object is skipped (the object would be shot out;
#: the thinned collision hulls lie up to ~1.1 mm inside the mesh the planner sees).
OBJECT_PENETRATION_TOL_M = 2e-3

ProgressFn = Callable[[int, int], None]


def _link_name(finger: int, link: int) -> str:
    return f"finger_{int(finger)}_{('proximal', 'distal')[int(link)]}"


def world_T_object(layout: StartLayout) -> np.ndarray:
    """4x4 (m) of the placed object's own frame in the world."""
    w, x, y, z = layout.object_wxyz
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([x, y, z, w]).as_matrix()
    T[:3, 3] = layout.object_position_m
    return T


def world_T_gripper(layout: StartLayout, grasp: Grasp | np.ndarray) -> np.ndarray:
    """4x4 (m) of the palm frame for a grasp planned on `layout.placed` (a Grasp, or its object_T_gripper in mm)."""
    oTg = np.array(grasp.object_T_gripper if isinstance(grasp, Grasp) else grasp, dtype=float)
    oTg[:3, 3] *= 1e-3
    return world_T_object(layout) @ oTg


def gripper_pose(layout: StartLayout,
                 grasp: Grasp | np.ndarray) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """(position_m, wxyz) of the palm frame, as `Scene(gripper_pose=...)` takes it."""
    T = world_T_gripper(layout, grasp)
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return T[:3, 3].copy(), (float(w), float(x), float(y), float(z))


def grasp_scene(design: GripperDesign, obj: Any, layout: StartLayout, grasp: Grasp, *, mechanism: str | None = None,
                seed: int = 0, approach: str = "top") -> Scene:
    """A close-trial scene with the gripper at the planned pose and the object placed without jitter."""
    return Scene(design, obj, mechanism=mechanism, seed=seed, gripper_pose=gripper_pose(layout, grasp), jitter=False,
                 approach=approach)


def _penetration_m(scene: Scene, other: int) -> float:
    """Deepest penetration (m, >= 0) of any gripper link into body `other` at the current state."""
    c = scene.world.client
    c.performCollisionDetection()
    pts = c.getClosestPoints(scene.gripper_id, other, 0.0)
    return max([0.0] + [-float(p[8]) for p in pts])


def start_refusal(scene: Scene) -> str | None:
    """Why a scene with the gripper at a planned pose cannot start (in the table or in the object), or None."""
    table = _penetration_m(scene, scene.world.table_id)
    if table > TABLE_PENETRATION_TOL_M:
        return (f"gripper starts below the table: {table * 1e3:.1f} mm deep (the collision hulls against the "
                "planner's CAD palm and link outlines)")
    pen = _penetration_m(scene, scene.object_id)
    if pen > OBJECT_PENETRATION_TOL_M:
        return (f"gripper starts inside the object: {pen * 1e3:.1f} mm deep (the collision hulls against the "
                "planner's outline and surface-point checks)")
    return None


@dataclass(frozen=True)
class CheckRow:
    """One grasp: the planner's prediction beside the simulation's close trial."""

    object: str
    grasp_index: int  # index into plan_grasps(design, layout.placed, num_grasps=planned_per_object, seed)
    planner_links: tuple[str, ...]  # links the planner puts in contact at the end of closing
    sim_links: tuple[str, ...]  # links pressing on the object (> CONTACT_FORCE_N) at stall
    sim_touched: tuple[str, ...]  # links that touched the object at any time during the trial
    q_planner_rad: np.ndarray  # (2, 2)
    q_sim_rad: np.ndarray  # (2, 2) at the end of closing (stall)
    object_displacement_mm: float  # object frame origin, start of the trial -> stall
    object_rotation_deg: float
    outcome: str  # held / caged / ejected / missed (studio.sim.trial)
    reason: str
    start_penetration_mm: float  # gripper into the object at t = 0 (the planner's open pose clears it)
    contact_error_mm: dict[str, float] = field(default_factory=dict)  # per link touching in both, object frame
    #: the same, its part in the closing plane (gripper x-z): without the out-of-plane depth
    contact_error_inplane_mm: dict[str, float] = field(default_factory=dict)
    close_time_s: float = 0.0
    #: each finger's joint angles (2, 2) when it first touched the object (NaN: that finger never did)
    q_planner_contact_rad: np.ndarray = field(default_factory=lambda: np.full((2, 2), np.nan))
    q_sim_contact_rad: np.ndarray = field(default_factory=lambda: np.full((2, 2), np.nan))

    def dq_deg(self) -> np.ndarray:
        return np.degrees(np.abs(self.q_sim_rad - self.q_planner_rad))

    def dq_contact_deg(self) -> np.ndarray:
        """|Δq| (2, 2) at each finger's first touch; NaN where either side never touched."""
        return np.degrees(np.abs(self.q_sim_contact_rad - self.q_planner_contact_rad))

    def to_dict(self) -> dict[str, Any]:
        return {"object": self.object, "grasp_index": self.grasp_index, "planner_links": list(self.planner_links),
                "sim_links": list(self.sim_links), "sim_touched": list(self.sim_touched),
                "q_planner_deg": np.degrees(self.q_planner_rad).round(2).tolist(),
                "q_sim_deg": np.degrees(self.q_sim_rad).round(2).tolist(),
                "q_planner_contact_deg": np.degrees(self.q_planner_contact_rad).round(2).tolist(),
                "q_sim_contact_deg": np.degrees(self.q_sim_contact_rad).round(2).tolist(),
                "object_displacement_mm": self.object_displacement_mm,
                "object_rotation_deg": self.object_rotation_deg, "outcome": self.outcome, "reason": self.reason,
                "start_penetration_mm": self.start_penetration_mm, "contact_error_mm": dict(self.contact_error_mm),
                "contact_error_inplane_mm": dict(self.contact_error_inplane_mm),
                "close_time_s": self.close_time_s}


@dataclass(frozen=True)
class Skipped:
    object: str
    grasp_index: int  # -1: the whole object
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _pct(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if len(x) else math.nan


def _finite(x: np.ndarray) -> np.ndarray:
    return x[np.isfinite(x)]


def planner_first_touch_q(grasp: Grasp) -> np.ndarray:
    """(2, 2) each finger's joint angles at its first contact in the planner's closing (the first
    history sample after its free motion ends); NaN for a finger that never touched."""
    q = np.full((2, 2), np.nan)
    for f in range(2):
        free = np.asarray(grasp.free_mask[:, f], dtype=bool)
        if not free.all():
            q[f] = grasp.q_history_rad[int(np.argmin(free)), f]
    return q


def sim_first_touch_q(scene: Scene) -> np.ndarray:
    """(2, 2) each finger's joint angles at the physics step its first link touched; NaN if none did."""
    q_full = np.asarray(scene.q_full, dtype=float).reshape(-1, 2, 2)
    t_full = np.asarray(scene.t_full, dtype=float)
    q = np.full((2, 2), np.nan)
    for f in range(2):
        t = np.nanmin(scene.first_t[f]) if np.isfinite(scene.first_t[f]).any() else math.nan
        if math.isfinite(t) and len(t_full):
            # first_t is the time at the end of the step that made contact; q_full holds the start
            k = int(np.clip(np.searchsorted(t_full, t - scene.dt + 1e-9), 0, len(t_full) - 1))
            q[f] = q_full[k, f]
    return q


def _link_agreement(rows: Sequence[CheckRow], attr: str) -> dict[str, Any]:
    per_link: dict[str, dict[str, Any]] = {}
    n = len(rows)
    for name in LINKS:
        p = np.array([name in r.planner_links for r in rows], dtype=bool)
        s = np.array([name in getattr(r, attr) for r in rows], dtype=bool)
        both, p_only, s_only, neither = (int((p & s).sum()), int((p & ~s).sum()), int((~p & s).sum()),
                                         int((~p & ~s).sum()))
        per_link[name] = {"agreement": (both + neither) / n if n else math.nan, "both": both, "planner_only": p_only,
                          "sim_only": s_only, "neither": neither}
    exact = sum(set(r.planner_links) == set(getattr(r, attr)) for r in rows)
    total = sum(v["both"] + v["neither"] for v in per_link.values())
    return {"per_link": per_link, "all_links_agree": exact / n if n else math.nan,
            "link_agreement": total / (4 * n) if n else math.nan}


@dataclass(frozen=True)
class PlannerCheck:
    """The comparison over all sampled grasps; `summary()` and `markdown()` report it."""

    rows: list[CheckRow]
    skipped: list[Skipped]
    grasps_per_object: int
    planned_per_object: int
    seed: int
    mechanism: str
    objects: tuple[str, ...]
    seconds: float = 0.0
    engine: str = "pybullet"

    def summary(self) -> dict[str, Any]:
        rows = self.rows
        dq = np.array([r.dq_deg().reshape(4) for r in rows]).reshape(-1, 4)
        dqc = np.array([r.dq_contact_deg().reshape(4) for r in rows]).reshape(-1, 4)
        disp = np.array([r.object_displacement_mm for r in rows])
        errs = np.array([e for r in rows for e in r.contact_error_mm.values()])
        errs_plane = np.array([e for r in rows for e in r.contact_error_inplane_mm.values()])
        outcomes: dict[str, int] = {}
        for r in rows:
            outcomes[r.outcome] = outcomes.get(r.outcome, 0) + 1
        reasons: dict[str, int] = {}
        for s in self.skipped:
            key = s.reason.split(":")[0]
            reasons[key] = reasons.get(key, 0) + 1
        return {
            "num_compared": len(rows), "num_skipped": len(self.skipped), "skipped_reasons": reasons,
            "grasps_per_object": self.grasps_per_object, "planned_per_object": self.planned_per_object,
            "seed": self.seed, "mechanism": self.mechanism, "objects": list(self.objects),
            "links_at_stall": _link_agreement(rows, "sim_links"),
            "links_ever_touched": _link_agreement(rows, "sim_touched"),
            "dq_deg": {name: {"median": _pct(dq[:, k], 50), "p90": _pct(dq[:, k], 90)}
                       for k, name in enumerate(LINKS)},
            "dq_deg_all": {"median": _pct(dq.reshape(-1), 50), "p90": _pct(dq.reshape(-1), 90)},
            "dq_contact_deg": {name: {"median": _pct(_finite(dqc[:, k]), 50), "p90": _pct(_finite(dqc[:, k]), 90),
                                      "count": int(np.isfinite(dqc[:, k]).sum())} for k, name in enumerate(LINKS)},
            "dq_contact_deg_all": {"median": _pct(_finite(dqc.reshape(-1)), 50),
                                   "p90": _pct(_finite(dqc.reshape(-1)), 90)},
            "object_displacement_mm": {"median": _pct(disp, 50), "p90": _pct(disp, 90),
                                       "max": float(disp.max()) if len(disp) else math.nan},
            "contact_error_mm": {"count": int(len(errs)), "median": _pct(errs, 50), "p90": _pct(errs, 90),
                                 "inplane_median": _pct(errs_plane, 50), "inplane_p90": _pct(errs_plane, 90)},
            "outcomes": outcomes, "seconds": self.seconds, "engine": self.engine,
        }

    def to_dict(self) -> dict[str, Any]:
        """Summary, rows and skipped grasps, JSON-ready (NaN -> None)."""
        return _json_safe({"summary": self.summary(), "rows": [r.to_dict() for r in self.rows],
                           "skipped": [s.to_dict() for s in self.skipped]})

    def markdown(self) -> str:
        s = self.summary()
        la, le = s["links_at_stall"], s["links_ever_touched"]
        why = ", ".join(f"{k}: {v}" for k, v in s["skipped_reasons"].items())
        lines = [f"Planner vs {self.engine} close: {s['num_compared']} grasps compared ({s['mechanism']}, "
                 f"seed {s['seed']}, "
                 f"{s['grasps_per_object']} sampled of {s['planned_per_object']} planned per object), "
                 f"{s['num_skipped']} skipped" + (f" ({why})" if why else "") + ".", "",
                 "| link | agreement (at stall) | both | planner only | sim only | neither "
                 "| agreement (ever touched) |",
                 "|---|---:|---:|---:|---:|---:|---:|"]
        for name in LINKS:
            a, e = la["per_link"][name], le["per_link"][name]
            lines.append(f"| {name} | {a['agreement']:.0%} | {a['both']} | {a['planner_only']} | {a['sim_only']} | "
                         f"{a['neither']} | {e['agreement']:.0%} |")
        lines.append(f"| all four | {la['all_links_agree']:.0%} | | | | | {le['all_links_agree']:.0%} |")
        lines += ["", "| joint | abs dq at first touch, median [deg] | p90 | fingers | abs dq at stall, median [deg] "
                  "| p90 |", "|---|---:|---:|---:|---:|---:|"]
        for name, v in s["dq_deg"].items():
            c = s["dq_contact_deg"][name]
            lines.append(f"| {name} | {c['median']:.1f} | {c['p90']:.1f} | {c['count']} | {v['median']:.1f} | "
                         f"{v['p90']:.1f} |")
        d, c = s["object_displacement_mm"], s["contact_error_mm"]
        lines += ["", f"Object moved (planner: 0): median {d['median']:.1f} mm, p90 {d['p90']:.1f} mm, max "
                      f"{d['max']:.1f} mm. Contact location, links touching in both (object frame): median "
                      f"{c['median']:.1f} mm, p90 {c['p90']:.1f} mm over {c['count']} contacts "
                      f"(in the closing plane: median "
                      f"{c['inplane_median']:.1f} mm, p90 {c['inplane_p90']:.1f} mm). Sim outcomes: "
                      + ", ".join(f"{k} {v}" for k, v in sorted(s["outcomes"].items())) + "."]
        return "\n".join(lines)


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _sample(grasps: list[Grasp], seed: int, name: str) -> list[int]:
    rng = np.random.default_rng((int(seed), zlib.crc32(name.encode()), 6))
    return [int(i) for i in rng.permutation(len(grasps))]


def _run_one(design: GripperDesign, obj: Any, layout: StartLayout, grasp: Grasp, index: int, mechanism: str,
             seed: int, approach: str) -> CheckRow | Skipped:
    name = grasp.object_name
    try:
        scene = grasp_scene(design, obj, layout, grasp, mechanism=mechanism, seed=seed, approach=approach)
    except SimulationError as exc:
        return Skipped(name, index, f"scene: {exc}")
    try:
        why = start_refusal(scene)
        if why is not None:
            return Skipped(name, index, why)
        start_pen = _penetration_m(scene, scene.object_id) * 1e3
        return measure_row(grasp, index, scene, start_pen, lambda: close_phase(scene, None, None),
                           lambda: np.array(scene.q_full[-4:]).reshape(2, 2), lambda: sim_first_touch_q(scene))
    finally:
        scene.close_world()


def measure_row(grasp: Grasp, index: int, scene: Any, start_penetration_mm: float,
                close: Callable[[], tuple[str, str, dict[str, float]]], q_stall: Callable[[], np.ndarray],
                q_first_touch: Callable[[], np.ndarray]) -> CheckRow | Skipped:
    """Close a scene built at the planned pose (either engine's: `object_pose`, `contact_forces`, `first_t`)
    and compare what it did with the planner's prediction."""
    name = grasp.object_name
    p0, q0 = scene.object_pose()
    try:
        outcome, reason, metrics = close()
    except SimulationError as exc:
        return Skipped(name, index, f"simulation diverged: {exc}")
    p1, q1 = scene.object_pose()
    force, point, _ = scene.contact_forces()
    sim_links = tuple(_link_name(i, j) for i in range(2) for j in range(2) if force[i, j] > CONTACT_FORCE_N)
    touched = tuple(_link_name(i, j) for i in range(2) for j in range(2) if np.isfinite(scene.first_t[i, j]))
    # contact locations in the object's frame at stall, against the planner's
    R1 = Rotation.from_quat([q1[1], q1[2], q1[3], q1[0]])
    errors: dict[str, float] = {}
    inplane: dict[str, float] = {}
    R_g = np.asarray(grasp.object_T_gripper)[:3, :3]
    planned = {_link_name(f, k): p for f, k, p in zip(grasp.contact_finger, grasp.contact_link,
                                                       grasp.contact_points_mm, strict=True)}
    for i in range(2):
        for j in range(2):
            ln = _link_name(i, j)
            if ln in planned and ln in sim_links:
                local = R1.inv().apply(point[i, j] - p1) * 1e3
                e = R_g.T @ (local - planned[ln])
                errors[ln] = float(np.linalg.norm(e))
                inplane[ln] = float(math.hypot(e[0], e[2]))
    rot = Rotation.from_quat([q0[1], q0[2], q0[3], q0[0]]).inv() * R1
    return CheckRow(
        object=name, grasp_index=index, planner_links=tuple(sorted({_link_name(f, k) for f, k in
                                                                    zip(grasp.contact_finger, grasp.contact_link,
                                                                        strict=True)})),
        sim_links=sim_links, sim_touched=touched, q_planner_rad=np.array(grasp.q_final_rad, dtype=float),
        q_sim_rad=q_stall(), object_displacement_mm=float(np.linalg.norm(p1 - p0)) * 1e3,
        object_rotation_deg=float(np.degrees(rot.magnitude())), outcome=outcome, reason=reason,
        start_penetration_mm=start_penetration_mm, contact_error_mm=errors, contact_error_inplane_mm=inplane,
        close_time_s=float(metrics.get("close_time_s", scene.t - SETTLE_S)),
        q_planner_contact_rad=planner_first_touch_q(grasp), q_sim_contact_rad=q_first_touch())


def check_planner(design: GripperDesign, objects: Sequence[Any], *, grasps_per_object: int, seed: int = 0,
                  mechanism: str | None = None, progress: ProgressFn | None = None, planned_per_object: int = 42,
                  approach: str = "top", engine: str = "pybullet") -> PlannerCheck:
    """Compare the planner's contact prediction with close trials in pybullet or MuJoCo.

    Args:
        design: the gripper design.
        objects: library names or HouseholdObjects.
        grasps_per_object: grasps compared per object, sampled (seeded) from the planned ones; a
            skipped grasp is replaced by the next in the sample while planned grasps remain.
        seed: the planner's seed and the sample's.
        mechanism: override the design's mechanism (planner and simulation).
        progress: called with (trials done, trials wanted).
        planned_per_object: grasps planned per object to sample from (the pool's --per-object).
        approach: the simulation's placement rule ("top": elongated objects laid on their side).
        engine: "pybullet" or "mujoco" (`studio.sim.mujoco_planned`); the same rows and summary.
    """
    if grasps_per_object < 1:
        raise SimulationError(f"grasps_per_object={grasps_per_object} must be at least 1")
    if engine not in ENGINES:
        raise SimulationError(f"engine {engine!r} is unknown; choose one of: {', '.join(ENGINES)}")
    run_one = _run_one
    if engine == "mujoco":
        from studio.sim.mujoco_planned import run_planned_close  # mujoco only with the engine

        run_one = run_planned_close
    mech = mechanism or design.mechanism
    start = time.perf_counter()
    objs = [get_object(o) if isinstance(o, str) else o for o in objects]
    names = tuple(object_name(o) for o in objs)
    rows: list[CheckRow] = []
    skipped: list[Skipped] = []
    wanted = grasps_per_object * len(objs)
    done = 0
    for obj in objs:
        layout = start_layout(design, obj, rng=None, approach=approach)
        placed = layout.placed
        grasps = plan_grasps(design, placed, num_grasps=max(planned_per_object, grasps_per_object), seed=seed,
                             mechanism=mech)
        name = object_name(obj)
        if not grasps:
            skipped.append(Skipped(name, -1, "no planned grasp: the planner found none on this object as the "
                                             "simulation places it (elongated objects laid on their side)"))
            done += grasps_per_object
            if progress is not None:
                progress(done, wanted)
            continue
        got = 0
        for idx in _sample(grasps, seed, name):
            if got >= grasps_per_object:
                break
            res = run_one(design, obj, layout, grasps[idx], idx, mech, seed, approach)
            if isinstance(res, Skipped):
                skipped.append(res)
                continue
            rows.append(res)
            got += 1
            done += 1
            if progress is not None:
                progress(done, wanted)
        done += grasps_per_object - got
    return PlannerCheck(rows, skipped, grasps_per_object, planned_per_object, seed, mech, names,
                        time.perf_counter() - start, engine)
