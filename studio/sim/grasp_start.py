"""Any planned grasp as a trial: the gripper starts at pose K of a saved grasp pool (SI in the world, mm in the pool).

`GraspStart.from_pool(pool, k)` takes grasp K of a `studio.grasp.pool.GraspPool`; its
`scene(...)` builds the simulation with the object exactly as the pool planned it (the library
object as given, resting on the table: the planner's object frame with the table at z = 0) and
the palm at world_T_object @ object_T_gripper, as `studio.sim.planner_check` places planned
grasps (`planner_check.gripper_pose`). A start inside the table or inside the object is refused
with a SimulationError that says how deep (`planner_check.start_refusal`).

`parse_grasp_spec("POOL.npz:K")` / `"POOL.npz:all"` reads the CLI's --grasp argument.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from objects.library import get_object
from studio.design import GripperDesign, design_from_mapping
from studio.errors import SimulationError, StudioError
from studio.grasp.pool import GraspPool
from studio.sim import world as pbw
from studio.sim.layout import start_layout
from studio.sim.planner_check import gripper_pose, start_refusal
from studio.sim.trajectory import Trajectory
from studio.sim.trial import Scene


class GraspSpecError(StudioError):
    """A --grasp POOL.npz:K argument names no file, no grasp, or a grasp the simulator cannot start."""


@dataclass(frozen=True)
class GraspStart:
    """Where grasp `index` of a pool puts the gripper: its pose in the object frame (mm) and what it predicts."""

    pool: str
    index: int
    object_name: str
    object_T_gripper_mm: np.ndarray  # (4, 4)
    planned_links: tuple[str, ...]
    q_planned_rad: np.ndarray  # (2, 2) at the end of the planner's closing
    design: dict[str, Any] | None = None  # the design the pool was planned with
    object_pose: str = "upright"  # how the pool posed the object: as the library gives it, or "on_side"

    @classmethod
    def from_pool(cls, pool: Any, index: int, *, source: str = "pool") -> GraspStart:
        if not 0 <= int(index) < len(pool):
            raise GraspSpecError(f"grasp {index} is not in {source}; allowed: 0 to {len(pool) - 1}")
        k = int(index)
        n = int(pool.num_contacts[k])
        links = tuple(sorted({f"finger_{int(f)}_{('proximal', 'distal')[int(j)]}"
                              for f, j in zip(pool.contact_finger[k, :n], pool.contact_link[k, :n], strict=True)}))
        return cls(pool=source, index=k, object_name=pool.object_names[int(pool.object_index[k])],
                   object_T_gripper_mm=np.array(pool.object_T_gripper[k], dtype=float), planned_links=links,
                   q_planned_rad=np.array(pool.q_final_rad[k], dtype=float),
                   design=pool.metadata.get("design"),
                   object_pose=str(pool.metadata.get("object_poses", {}).get(
                       pool.object_names[int(pool.object_index[k])], "upright")))

    def planned_design(self) -> GripperDesign | None:
        return design_from_mapping(self.design, source=f"{self.pool} metadata") if self.design else None

    def obj(self) -> Any:
        """The library object the pool planned on, posed as it was planned (laid on its side if so)."""
        obj = get_object(self.object_name)
        return obj.laid_on_side() if self.object_pose == "on_side" else obj

    def scene(self, design: GripperDesign, obj: Any, *, mechanism: str | None = None, seed: int = 0,
              time_step_s: float | None = None, solver_iterations: int | None = None) -> Any:
        """The Scene with the gripper at the planned pose; refused (SimulationError) if it starts in the table
        or the object."""
        layout = start_layout(design, obj, rng=None, approach="planned")
        scene = Scene(design, obj, mechanism=mechanism, seed=seed,
                      gripper_pose=gripper_pose(layout, self.object_T_gripper_mm), jitter=False, approach="planned",
                      time_step_s=pbw.TIME_STEP_S if time_step_s is None else time_step_s,
                      solver_iterations=pbw.SOLVER_ITERATIONS if solver_iterations is None else solver_iterations)
        why = start_refusal(scene)
        if why is not None:
            scene.close_world()
            raise SimulationError(f"grasp {self.index} of {self.pool} ({self.object_name}) cannot start: {why}")
        return scene

    def annotate(self, traj: Trajectory) -> Trajectory:
        """The trajectory with this start (pool, index, planned links and joint angles) in its metadata."""
        meta = {**traj.metadata, "approach": "planned",
                "grasp": {"pool": self.pool, "index": self.index, "object": self.object_name,
                          "planned_links": list(self.planned_links),
                          "q_planned_deg": np.degrees(self.q_planned_rad).round(2).tolist(),
                          "object_T_gripper_mm": self.object_T_gripper_mm.round(4).tolist()}}
        return dataclasses.replace(traj, metadata=meta)


def parse_grasp_spec(spec: str) -> tuple[Any, list[int], str]:
    """'POOL.npz:K' or 'POOL.npz:all' -> (the loaded GraspPool, grasp indices, the pool's path)."""
    path, sep, which = spec.rpartition(":")
    if not sep or not path:
        raise GraspSpecError(f"--grasp {spec!r}: expected POOL.npz:K (a grasp index) or POOL.npz:all")
    pool = GraspPool.load(Path(path))
    if which == "all":
        return pool, list(range(len(pool))), path
    try:
        k = int(which)
    except ValueError:
        raise GraspSpecError(f"--grasp {spec!r}: {which!r} is neither a grasp index nor 'all'") from None
    if not 0 <= k < len(pool):
        raise GraspSpecError(f"--grasp {spec!r}: grasp {k} is not in the pool; allowed: 0 to {len(pool) - 1}, all")
    return pool, [k], path
