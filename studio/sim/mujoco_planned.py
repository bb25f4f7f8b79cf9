"""Planned grasps in MuJoCo: the gripper at a pool's pose, as `studio.sim.planner_check` places it in pybullet.

The object rests on the table as the planner saw it (`start_layout(..., approach="planned")` or
the layout the caller planned on), without placement jitter; the palm frame is world_T_object @
object_T_gripper (`planner_check.gripper_pose`). A start deeper in the table or the object than
`planner_check`'s tolerances is refused, with the depth MuJoCo's collision gives (the most
negative contact distance after `mj_forward`, the same convex pieces as pybullet's).
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from cad.mjcf import DEFAULT_RECIPE, Recipe
from studio.design import GripperDesign
from studio.errors import SimulationError
from studio.grasp.planner import Grasp
from studio.sim.layout import StartLayout, start_layout
from studio.sim.mujoco_scene import MjScene
from studio.sim.mujoco_trial import close_in_mujoco, run_in_scene
from studio.sim.planner_check import (
    OBJECT_PENETRATION_TOL_M,
    TABLE_PENETRATION_TOL_M,
    CheckRow,
    Skipped,
    gripper_pose,
    measure_row,
)


def planned_scene(design: GripperDesign, obj: Any, layout: StartLayout, object_T_gripper: Any, *,
                  mechanism: str | None = None, seed: int = 0, approach: str = "planned",
                  recipe: Recipe = DEFAULT_RECIPE, time_step_s: float | None = None) -> MjScene:
    """An MjScene with the palm at a planned pose (a Grasp or its object_T_gripper in mm) on `layout`'s object."""
    return MjScene(design, obj, mechanism=mechanism, seed=seed, approach=approach, recipe=recipe,
                   time_step_s=time_step_s, jitter=False, gripper_pose=gripper_pose(layout, object_T_gripper))


def penetration_m(scene: MjScene, against: str) -> float:
    """Deepest penetration (m, >= 0) of any gripper geom into the "table" or the "object" at the current state."""
    m, d = scene.model, scene.data
    mujoco.mj_forward(m, d)
    if not d.ncon:
        return 0.0
    bodies = np.asarray(m.geom_bodyid)[d.contact.geom]
    target = 0 if against == "table" else scene.object_body_id
    gripper = scene.gripper_body_mask
    hit = ((bodies[:, 0] == target) & gripper[bodies[:, 1]]) | ((bodies[:, 1] == target) & gripper[bodies[:, 0]])
    if not hit.any():
        return 0.0
    return max(0.0, -float(d.contact.dist[hit].min()))


def start_refusal(scene: MjScene) -> str | None:
    """Why a MuJoCo scene at a planned pose cannot start (in the table or in the object), or None."""
    table = penetration_m(scene, "table")
    if table > TABLE_PENETRATION_TOL_M:
        return f"gripper starts below the table: {table * 1e3:.1f} mm deep (MuJoCo's collision of the hulls)"
    pen = penetration_m(scene, "object")
    if pen > OBJECT_PENETRATION_TOL_M:
        return f"gripper starts inside the object: {pen * 1e3:.1f} mm deep (MuJoCo's collision of the hulls)"
    return None


def refuse_or_keep(scene: MjScene, what: str) -> MjScene:
    """The scene, or a SimulationError naming `what` if its start is refused."""
    why = start_refusal(scene)
    if why is not None:
        raise SimulationError(f"{what} cannot start in MuJoCo: {why}")
    return scene


def first_touch_q(scene: MjScene) -> np.ndarray:
    """(2, 2) each finger's joint angles at the sensor sample before its first link touched; NaN if none did."""
    t_full = scene.sensor_records.column("t_s")
    q_full = scene.sensor_records.column("q_rad").reshape(-1, 2, 2)
    q = np.full((2, 2), np.nan)
    for f in range(2):
        if np.isfinite(scene.first_t[f]).any() and len(t_full):
            t = float(np.nanmin(scene.first_t[f]))
            k = int(np.clip(np.searchsorted(t_full, t - 1e-9) - 1, 0, len(t_full) - 1))
            q[f] = q_full[k, f]
    return q


def run_planned_close(design: GripperDesign, obj: Any, layout: StartLayout, grasp: Grasp, index: int,
                      mechanism: str, seed: int, approach: str) -> CheckRow | Skipped:
    """`planner_check`'s row for one planned grasp, closed in MuJoCo (its `run_one` for engine="mujoco")."""
    name = grasp.object_name
    try:
        scene = planned_scene(design, obj, layout, grasp, mechanism=mechanism, seed=seed, approach=approach)
    except SimulationError as exc:
        return Skipped(name, index, f"scene: {exc}")
    why = start_refusal(scene)
    if why is not None:
        return Skipped(name, index, why)
    start_pen_mm = penetration_m(scene, "object") * 1e3
    return measure_row(grasp, index, scene, start_pen_mm, lambda: close_in_mujoco(scene),
                       lambda: np.array(scene.sensor_records.last("q_rad")).reshape(2, 2),
                       lambda: first_touch_q(scene))


def run_planned_trial(design: GripperDesign, start: Any, trial: str = "close", *, mechanism: str | None = None,
                      seed: int = 0, progress: Any = None, cancel: Any = None, recipe: Recipe = DEFAULT_RECIPE,
                      time_step_s: float | None = None) -> Any:
    """A close or lift trial in MuJoCo from a planned grasp (`studio.sim.grasp_start.GraspStart`), annotated
    like the pybullet one; refused (SimulationError) if it starts in the table or the object."""
    obj = start.obj()
    layout = start_layout(design, obj, rng=None, approach="planned")
    scene = planned_scene(design, obj, layout, start.object_T_gripper_mm, mechanism=mechanism, seed=seed,
                          recipe=recipe, time_step_s=time_step_s)
    refuse_or_keep(scene, f"grasp {start.index} of {start.pool} ({start.object_name})")
    return start.annotate(run_in_scene(scene, trial, progress, cancel))
