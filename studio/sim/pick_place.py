"""Pick-and-place trial: the gripper on a 6-axis arm from pybullet_data picks the object and places it.

Stand-in arm: UFACTORY xArm6 (`xarm/xarm6_robot.urdf` shipped in pybullet_data); the paper used a
Yaskawa Motoman, which pybullet_data does not ship. The arm is position-controlled through
pybullet's inverse kinematics along straight Cartesian segments; the gripper hangs on its flange by
a fixed constraint and is actuated exactly as in the other trials (motor, tendon, springs). SI
units, world z up, table z = 0, the arm's base at the world origin.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from studio.design import GripperDesign
from studio.errors import SimulationError
from studio.sim import world as pbw
from studio.sim.layout import DOWN_WXYZ, start_layout
from studio.sim.outcome import CONTACT_FORCE_N
from studio.sim.phases import close_phase
from studio.sim.scene import Scene
from studio.sim.sequence import KEPT, progress_slice, smooth
from studio.sim.trajectory import Trajectory
from studio.sim.world import Vec

ARM_URDF = "xarm/xarm6_robot.urdf"
ARM_NAME = "UFACTORY xArm6 (pybullet_data), stand-in for the paper's Motoman"
ARM_FLANGE_LINK = "link6"
#: The prefix of the arm's bodies in the Trajectory ("arm_link1", …).
ARM_BODY_PREFIX = "arm_"
#: Where the object starts and where it is to be put (world xy of its footprint centre) [m].
PICK_XY_M = (0.40, -0.15)
PLACE_XY_M = (0.40, 0.15)
APPROACH_HEIGHT_M = 0.10
CARRY_HEIGHT_M = 0.15
#: Segment durations [s].
DESCEND_S = 0.8
LIFT_S = 0.8
CARRY_S = 1.5
RELEASE_S = 1.5
RETREAT_S = 0.6
REST_S = 0.5
#: The object is placed when it rests within this distance of the target, off the gripper.
PLACE_TOLERANCE_M = 0.03
#: Resting on the table: the object's lowest point (bounding box) at most this high.
RESTING_GAP_M = 0.004
#: IK target update period (the arm's joint controllers track between updates).
IK_PERIOD_STEPS = 10
ARM_JOINT_FORCE_NM = 200.0
FLANGE_MAX_FORCE_N = 2000.0


class _Arm:
    """The arm, its IK and the flange constraint holding the gripper."""

    def __init__(self, scene: Scene) -> None:
        w = scene.world
        self.world = w
        self.id = w.load_data_urdf(ARM_URDF, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), fixed_base=True)
        joints, links, _ = w.joint_table(self.id)
        self.flange = links[ARM_FLANGE_LINK]
        self.joints = [joints[f"joint{i}"] for i in range(1, 7)]
        self.link_names = ["link_base", *(f"link{i}" for i in range(1, 7))]
        self.link_ids = [links[n] for n in self.link_names]
        for link in range(-1, w.client.getNumJoints(self.id)):
            w.set_friction(self.id, [link], pbw.NEUTRAL_FRICTION)
        g = scene.gripper_id
        for a in (self.flange, links["link5"]):
            for b in range(-1, w.client.getNumJoints(g)):
                w.disable_collision(self.id, a, g, b)
        # the flange face is the palm's back face: the palm's extent behind its own frame
        palm_pos, _ = w.base_pose(g)
        aabb = w.client.getAABB(g, -1)
        self.palm_depth_m = float(aabb[1][2] - palm_pos[2])  # gripper points down: behind = +z

    def flange_target(self, palm_pos: Vec) -> tuple[list[float], tuple[float, ...]]:
        """World pose of the flange that puts the palm frame at `palm_pos`, pointing down."""
        return [palm_pos[0], palm_pos[1], palm_pos[2] + self.palm_depth_m], pbw.wxyz_to_xyzw(DOWN_WXYZ)

    def solve(self, palm_pos: Vec) -> list[float]:
        pos, orn = self.flange_target(palm_pos)
        q = self.world.client.calculateInverseKinematics(self.id, self.flange, pos, orn, maxNumIterations=200,
                                                         residualThreshold=1e-6)
        return list(q[:6])

    def reset(self, palm_pos: Vec) -> None:
        for _ in range(5):  # IK from the current state; a few resets converge on the pose
            self.world.reset_joints(self.id, self.joints, self.solve(palm_pos))

    def command(self, palm_pos: Vec) -> None:
        self.world.client.setJointMotorControlArray(
            self.id, self.joints, pbw.POSITION_CONTROL, targetPositions=self.solve(palm_pos),
            forces=[ARM_JOINT_FORCE_NM] * 6, positionGains=[0.3] * 6)

    def attach(self, gripper: int) -> int:
        """Fix the gripper to the flange in their current relative pose."""
        c = self.world.client
        fl = c.getLinkState(self.id, self.flange, computeForwardKinematics=1)
        fl_pos, fl_orn = fl[4], fl[5]
        gp, go = self.world.base_pose(gripper)
        inv_p, inv_o = c.invertTransform(fl_pos, fl_orn)
        rel_p, rel_o = c.multiplyTransforms(inv_p, inv_o, gp, go)
        return self.world.attach(self.id, self.flange, gripper, rel_p, pbw.xyzw_to_wxyz(rel_o), FLANGE_MAX_FORCE_N)


def run_pick_place(design: GripperDesign, obj: Any, *, mechanism: str | None = None, seed: int = 0,
                   progress: Callable[[float], None] | None = None,
                   cancel: Callable[[], bool] | None = None, solver_iterations: int | None = None,
                   time_step_s: float = pbw.TIME_STEP_S) -> Trajectory:
    """Approach, grasp (motor to stall), lift, carry 300 mm, put down, release, retreat.

    Outcome: "placed" (resting on the table within PLACE_TOLERANCE_M of the target and off the
    gripper), "dropped" (fell before the release), "not_placed" (elsewhere), or the closing's
    "ejected" / "missed". Metrics: placement_error_mm, carried_mm.
    """
    rng_layout = start_layout(design, obj, object_xy_m=PICK_XY_M)
    grasp = np.array(rng_layout.palm_position_m)
    above = grasp + (0.0, 0.0, APPROACH_HEIGHT_M)
    scene = Scene(design, obj, mechanism=mechanism, seed=seed, object_xy_m=PICK_XY_M,
                  gripper_pose=(above, DOWN_WXYZ),
                  solver_iterations=pbw.SOLVER_ITERATIONS if solver_iterations is None else solver_iterations,
                  time_step_s=time_step_s)
    try:
        arm = _Arm(scene)
        arm.reset(above)
        # re-seat the gripper on the flange exactly, then hand it from the world mount to the arm
        flange_pos, _ = arm.flange_target(above)
        fl = scene.world.client.getLinkState(arm.id, arm.flange, computeForwardKinematics=1)
        err = float(np.linalg.norm(np.array(fl[4]) - np.array(flange_pos)))
        if err > 0.005:
            raise SimulationError(
                f"the arm cannot reach the approach pose above the object (IK error {err * 1e3:.1f} mm)")
        scene.world.client.removeConstraint(scene.mount)
        arm.attach(scene.gripper_id)
        arm.command(above)
        scene.extra_bodies = [(ARM_BODY_PREFIX + n, arm.id, link)
                              for n, link in zip(arm.link_names, arm.link_ids, strict=True)]
        place = np.array([PLACE_XY_M[0] - PICK_XY_M[0], PLACE_XY_M[1] - PICK_XY_M[1], 0.0])
        lifted = grasp + (0.0, 0.0, CARRY_HEIGHT_M)
        over_target = lifted + place
        put_down = grasp + place + (0.0, 0.0, 0.004)

        def move(a: np.ndarray, b: np.ndarray, seconds: float, lo: float, hi: float) -> None:
            t0 = scene.t

            def on_step(s: Scene) -> None:
                if s.steps % IK_PERIOD_STEPS == 0:
                    arm.command(a + (b - a) * smooth((s.t - t0) / seconds))

            scene.on_step = on_step
            scene.run(seconds + 0.2, progress=progress_slice(progress, lo, hi), cancel=cancel)
            scene.on_step = None

        move(above, grasp, DESCEND_S, 0.0, 0.15)
        outcome, reason, metrics = close_phase(scene, progress_slice(progress, 0.15, 0.35), cancel)
        if outcome not in KEPT:
            return scene.trajectory("pick_place", outcome, f"not picked: {reason}", metrics, _meta())
        p_grasped, _ = scene.object_pose()
        move(grasp, lifted, LIFT_S, 0.35, 0.5)
        move(lifted, over_target, CARRY_S, 0.5, 0.7)
        move(over_target, put_down, DESCEND_S, 0.7, 0.8)
        in_hand_before_release = all(scene.fingers_in_contact())
        scene.set_motor(-1.0)
        scene.run(RELEASE_S, progress=progress_slice(progress, 0.8, 0.9), cancel=cancel)
        move(put_down, put_down + (0.0, 0.0, APPROACH_HEIGHT_M), RETREAT_S, 0.9, 0.97)
        scene.run(REST_S, progress=progress_slice(progress, 0.97, 1.0), cancel=cancel)
        p_end, _ = scene.object_pose()
        target_xy = np.asarray(scene.layout.object_position_m[:2]) + place[:2]
        error = float(np.linalg.norm(p_end[:2] - target_xy))
        lowest_m = float(scene.world.client.getAABB(scene.object_id, -1)[0][2])
        resting = lowest_m < RESTING_GAP_M
        touching = scene.contact_forces()[0].sum() + scene.contact_forces()[2] > CONTACT_FORCE_N
        metrics.update(placement_error_mm=error * 1e3,
                       carried_mm=float(np.linalg.norm(p_end[:2] - p_grasped[:2])) * 1e3)
        if resting and not touching and error < PLACE_TOLERANCE_M:
            outcome = "placed"
            reason = f"placed {error * 1e3:.1f} mm from the target after a {metrics['carried_mm']:.0f} mm carry"
        elif not in_hand_before_release:
            outcome = "dropped"
            reason = (f"the object left the fingers before the release and lies {error * 1e3:.0f} mm from the "
                      f"target")
        else:
            outcome = "not_placed"
            reason = (f"released but it lies {error * 1e3:.0f} mm from the target"
                      + (" and still touches the gripper" if touching else "")
                      + ("" if resting else f" with its lowest point {lowest_m * 1e3:.0f} mm above the table"))
        return scene.trajectory("pick_place", outcome, reason, metrics, _meta())
    finally:
        scene.close_world()


def _meta() -> dict[str, Any]:
    return {"arm": ARM_NAME, "arm_urdf": ARM_URDF, "pick_xy_m": list(PICK_XY_M), "place_xy_m": list(PLACE_XY_M)}
