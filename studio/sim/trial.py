"""Physics trials (close, lift, pick_place) of a design on an object; SI units, world z up, table z = 0.

The gripper comes from the CAD URDF; its finger joints are torque-driven each step by the
actuation model (motor + tendon network + springs + damping), never position-scripted; the
object is a rigid body from its convex collision pieces with its own mass and inertia. The
outcome is decided from contacts and object motion after the fact, with the same rules for
every mechanism and object.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from studio.design import MECHANISMS, GripperDesign
from studio.errors import JobCancelledError, SimulationDivergedError, SimulationError
from studio.sensors import HallEncoder
from studio.sim import world as pbw
from studio.sim.actuation import FingerDrive
from studio.sim.layout import DOWN_WXYZ as DOWN_WXYZ  # re-exported: the studio's layout preview reads them
from studio.sim.layout import FINGER_GAP_MARGIN_M as FINGER_GAP_MARGIN_M
from studio.sim.layout import MAX_HULL_VERTICES, ObjectModel, start_layout
from studio.sim.layout import PALM_CLEARANCE_M as PALM_CLEARANCE_M
from studio.sim.layout import TABLE_CLEARANCE_M as TABLE_CLEARANCE_M
from studio.sim.layout import placed_object as placed_object
from studio.sim.outcome import CONTACT_FORCE_N as CONTACT_FORCE_N
from studio.sim.outcome import EJECT_DISPLACEMENT_MM as EJECT_DISPLACEMENT_MM
from studio.sim.outcome import Evidence, Verdict, classify, fingers_pressing
from studio.sim.trajectory import ENGINES as ENGINES
from studio.sim.trajectory import Trajectory

TRIALS = ("close", "lift", "pick_place")

#: Replay sampling period (the studio animates at this rate).
RECORD_PERIOD_S = 0.01
#: The object settles on the table this long before the motor starts.
SETTLE_S = 0.2
#: Closing has stalled when both spools turn slower than this fraction of no-load speed while
#: the tendon force is at least STALL_FORCE_RATIO of the maximum, for STALL_HOLD_S.
STALL_SPEED_RATIO = 0.01
STALL_FORCE_RATIO = 0.95
STALL_HOLD_S = 0.05
#: Lift and shake profile.
LIFT_HEIGHT_M = 0.10
LIFT_S = 0.6
SHAKE_AMPLITUDE_M = 0.015
SHAKE_HZ = 2.0
SHAKE_S = 1.0
HOLD_S = 0.3
#: The mount (fixed constraint) of the gripper base.
MOUNT_MAX_FORCE_N = 500.0
#: Divergence limits.
JOINT_LIMIT_SLACK_RAD = 0.35
MAX_JOINT_SPEED_RAD_S = 200.0
MAX_SPOOL_SPEED_RATIO = 10.0

ProgressFn = Callable[[float], None]
CancelFn = Callable[[], bool]

_LINKS = ("proximal", "distal")


# ---------------------------------------------------------------- scene


@dataclass
class _Recorder:
    names: list[str]
    t: list[float] = field(default_factory=list)
    pos: list[np.ndarray] = field(default_factory=list)
    quat: list[np.ndarray] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    force: list[tuple[float, float]] = field(default_factory=list)
    carriage: list[tuple[float, float]] = field(default_factory=list)
    speed: list[tuple[float, float]] = field(default_factory=list)
    current: list[tuple[float, float]] = field(default_factory=list)
    cforce: list[np.ndarray] = field(default_factory=list)
    cpoint: list[np.ndarray] = field(default_factory=list)
    palm_force: list[float] = field(default_factory=list)


class Scene:
    """A world with the gripper on a movable mount (or an arm), the object on the table.

    Args:
        design: the gripper design.
        obj: a HouseholdObject (library or imported), or None for free-air trials.
        mechanism: tendon network (default: the design's).
        seed: seeds the object's placement jitter and the sensor noise.
        gripper_pose: (position_m, wxyz) of the palm frame; default from `start_layout`.
        object_xy_m: where the object's footprint centre goes on the table.
        jitter: whether to jitter the object's placement.
        approach: "top" or "side" (see `studio.sim.layout.start_layout`).
        time_step_s: physics step (the recipe: 1 ms).
        solver_iterations: constraint-solver iterations (the recipe: 50).
    """

    def __init__(self, design: GripperDesign, obj: Any | None, *, mechanism: str | None = None, seed: int = 0,
                 gripper_pose: tuple[pbw.Vec, Sequence[float]] | None = None,
                 object_xy_m: Sequence[float] = (0.0, 0.0), jitter: bool = True, approach: str = "top",
                 time_step_s: float = pbw.TIME_STEP_S, solver_iterations: int = pbw.SOLVER_ITERATIONS) -> None:
        self.design = design
        self.mechanism = mechanism or design.mechanism
        if self.mechanism not in MECHANISMS:
            raise SimulationError(f"mechanism {self.mechanism!r} is unknown; choose one of: {', '.join(MECHANISMS)}")
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.world = pbw.World(time_step_s, solver_iterations)
        self.dt = self.world.time_step_s
        self.t = 0.0
        self.steps = 0
        w = self.world
        c = w.client
        # ---- object
        self.object_model: ObjectModel | None = None
        self.object_id = -1
        layout = start_layout(design, obj, object_xy_m=object_xy_m, rng=self.rng if jitter else None,
                              approach=approach)
        self.approach = approach
        self.layout = layout
        self.object_xy = (float(object_xy_m[0]), float(object_xy_m[1]))
        self.palm_height_m = float(layout.palm_position_m[2])
        if layout.object_model is not None:
            self.object_model = om = layout.object_model
            self.object_id = w.add_convex_body(om.pieces_m, om.mass_kg, om.com_m, om.inertia_kg_m2,
                                               layout.object_position_m, layout.object_wxyz)
            w.set_friction(self.object_id, [-1], om.friction_ratio)
        pose = gripper_pose if gripper_pose is not None else (layout.palm_position_m, layout.palm_wxyz)
        self.mount_pos = np.array(pose[0], dtype=float)
        self.mount_wxyz = tuple(float(v) for v in pose[1])
        urdf = pbw.gripper_urdf(design)
        self.gripper_id = g = w.load_urdf(urdf, self.mount_pos, self.mount_wxyz, self_collision=True)
        joints, links, limits = w.joint_table(g)
        self.body_names: list[str] = ["palm"]
        self.body_links: list[int] = [links["palm"]] if "palm" in links else [-1]
        self.finger_joints: list[int] = []
        self.drive_joints: list[int] = []
        self.link_role: dict[int, tuple[int, int]] = {}
        self.palm_links: set[int] = {-1}
        for i in range(2):
            for role in pbw.GRIPPER_LINK_ROLES:
                name = f"finger_{i}_{role}"
                if name not in links:
                    raise SimulationError(f"the gripper URDF {str(urdf)!r} has no link {name!r}")
                self.body_names.append(name)
                self.body_links.append(links[name])
            for j, jn in enumerate(pbw.FINGER_JOINTS):
                idx = joints[f"finger_{i}_{jn}"]
                self.finger_joints.append(idx)
                self.link_role[links[f"finger_{i}_{_LINKS[j]}"]] = (i, j)
            self.palm_links.add(links[f"finger_{i}_knuckle"])
            self.drive_joints += [joints[f"finger_{i}_carriage_joint"], joints[f"finger_{i}_spool_joint"]]
        lo, hi = limits[self.drive_joints[0]]
        # the carriage slot's travel (the URDF limit); the tendon state itself is never clipped
        self._carriage_range = (lo, hi) if hi > lo else (0.0, math.inf)
        self.joint_lower = [limits[j][0] for j in self.finger_joints]
        self.joint_upper = [limits[j][1] for j in self.finger_joints]
        w.reset_joints(g, self.finger_joints, self.joint_lower)  # the fingers start on their open stops
        if gripper_pose is None:
            self._clear_the_table(g)
        self._self_collision_fingers_only(links)
        w.disable_motors(g, self.finger_joints)
        w.set_friction(g, [-1, *range(c.getNumJoints(g))], design.finger_friction_ratio)
        self.mount = w.add_fixed_anchor(g, self.mount_pos, self.mount_wxyz, MOUNT_MAX_FORCE_N)
        self.drives = [FingerDrive(design, self.mechanism, self.dt) for _ in range(2)]
        for d in self.drives:
            d.command = 0.0
        self.encoder = HallEncoder.from_design(design)
        self.extra_bodies: list[tuple[str, int, int]] = []  # (name, body, link) recorded too (arm)
        # ---- per-step state
        self.q_full: list[float] = []
        self.t_full: list[float] = []
        self.first_t = np.full((2, 2), np.nan)
        self.first_p = np.full((2, 2, 3), np.nan)
        self.on_step: Callable[[Scene], None] | None = None
        self.rec: _Recorder | None = None
        self.max_limit_violation_rad = 0.0
        self._last_contacts: tuple[Any, ...] = ()
        self._spool_history: list[tuple[float, tuple[float, ...]]] = []
        self.motor_start_t = 0.0
        self.close_evidence: Evidence | None = None
        self.verdict: Verdict | None = None

    # ---------------------------------------------------------------- setup helpers

    def _self_collision_fingers_only(self, links: dict[str, int]) -> None:
        """Only the two fingers' phalanges collide with each other; every other link pair is filtered."""
        w, g = self.world, self.gripper_id
        all_links = sorted(set(links.values()))
        phalanges = {0: {links["finger_0_proximal"], links["finger_0_distal"]},
                     1: {links["finger_1_proximal"], links["finger_1_distal"]}}
        for a_i, a in enumerate(all_links):
            for b in all_links[a_i + 1:]:
                if (a in phalanges[0] and b in phalanges[1]) or (a in phalanges[1] and b in phalanges[0]):
                    continue
                w.disable_collision(g, a, g, b)

    def _clear_the_table(self, g: int) -> None:
        """Raise the gripper if any of its links starts below the table (e.g. the palm, side approach)."""
        c = self.world.client
        c.performCollisionDetection()  # bring the bounding boxes up to date
        lowest = min(c.getAABB(g, link)[0][2] for link in range(-1, c.getNumJoints(g)))
        if lowest < TABLE_CLEARANCE_M:
            self.mount_pos[2] += TABLE_CLEARANCE_M - lowest
            pos, orn = c.getBasePositionAndOrientation(g)
            c.resetBasePositionAndOrientation(g, (pos[0], pos[1], pos[2] + TABLE_CLEARANCE_M - lowest), orn)
            self.palm_height_m = float(self.mount_pos[2])

    def close_world(self) -> None:
        self.world.close()

    # ---------------------------------------------------------------- the loop

    def run(self, duration_s: float, *, stop: Callable[[Scene], bool] | None = None,
            progress: Callable[[float], None] | None = None, cancel: CancelFn | None = None) -> None:
        """Advance the physics for up to `duration_s` (or until `stop` says so at a record instant)."""
        c = self.world.client
        g = self.gripper_id
        fj = self.finger_joints
        get_states = c.getJointStates
        set_control = c.setJointMotorControlArray
        step = c.stepSimulation
        get_contacts = c.getContactPoints
        torque_mode = pbw.TORQUE_CONTROL
        d0, d1 = self.drives
        obj = self.object_id
        dt = self.dt
        n = int(round(duration_s / dt))
        rec_every = int(round(RECORD_PERIOD_S / dt))
        qf, tf = self.q_full, self.t_full
        need_first = obj >= 0 and bool(np.isnan(self.first_t).any())
        on_step = self.on_step
        for k in range(n):
            js = get_states(g, fj)
            a, b, cc, dd = js[0], js[1], js[2], js[3]
            t1, t2 = d0.step(a[0], b[0], a[1], b[1])
            t3, t4 = d1.step(cc[0], dd[0], cc[1], dd[1])
            set_control(g, fj, torque_mode, forces=(t1, t2, t3, t4))
            if on_step is not None:
                on_step(self)
            step()
            self.steps += 1
            self.t = self.steps * dt
            qf.extend((a[0], b[0], cc[0], dd[0]))
            tf.append(self.t - dt)
            if need_first:
                self._last_contacts = get_contacts(g, obj)
                if self._last_contacts:
                    need_first = self._note_first_contacts(self._last_contacts)
            if self.steps % rec_every == 0:
                if not need_first and obj >= 0:
                    self._last_contacts = get_contacts(g, obj)
                self._record()
                self._check_divergence()
                if progress is not None:
                    progress((k + 1) / n)
                if cancel is not None and cancel():
                    raise JobCancelledError(f"trial cancelled at t = {self.t:.3f} s")
                if stop is not None and stop(self):
                    return

    def _note_first_contacts(self, contacts: tuple[Any, ...]) -> bool:
        for cp in contacts:
            role = self.link_role.get(cp[3])
            if role is not None and cp[9] > 0.0 and math.isnan(self.first_t[role]):
                self.first_t[role] = self.t
                self.first_p[role] = cp[6]
        return bool(np.isnan(self.first_t).any())

    def contact_forces(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Summed normal force per finger link, force-weighted contact point, palm+knuckle force."""
        force = np.zeros((2, 2))
        moment = np.zeros((2, 2, 3))
        palm = 0.0
        for cp in self._last_contacts:
            fn = cp[9]
            role = self.link_role.get(cp[3])
            if role is not None:
                force[role] += fn
                moment[role] += fn * np.asarray(cp[6])
            elif cp[3] in self.palm_links:
                palm += fn
        with np.errstate(invalid="ignore", divide="ignore"):
            point = np.where(force[..., None] > 0, moment / force[..., None], np.nan)
        return force, point, palm

    def _record(self) -> None:
        if self.rec is None:
            names = self.body_names + (["object"] if self.object_id >= 0 else []) + [n for n, _, _ in self.extra_bodies]
            self.rec = _Recorder(names)
        r = self.rec
        w, g = self.world, self.gripper_id
        frames = w.link_frames(g, self.body_links)
        if self.object_id >= 0:
            frames.append(w.base_pose(self.object_id))
        for _, body, link in self.extra_bodies:
            frames.extend(w.link_frames(body, [link]))
        pos = np.array([f[0] for f in frames])
        quat = np.array([pbw.xyzw_to_wxyz(f[1]) for f in frames])
        r.t.append(self.t)
        r.pos.append(pos)
        r.quat.append(quat)
        r.q.append(np.array(self.q_full[-4:]).reshape(2, 2))
        r.force.append((self.drives[0].tendon_force_n, self.drives[1].tendon_force_n))
        r.carriage.append((self.drives[0].carriage_mm(), self.drives[1].carriage_mm()))
        r.speed.append((self.drives[0].state.speed_rad_s, self.drives[1].state.speed_rad_s))
        r.current.append((self.drives[0].current_a(), self.drives[1].current_a()))
        cf, cp, palm = self.contact_forces()
        r.cforce.append(cf)
        r.cpoint.append(cp)
        r.palm_force.append(palm)
        self._show_drive_joints()

    def _show_drive_joints(self) -> None:
        """Pose the carriage and spool joints from the tendon state (they carry no load in the model)."""
        targets = []
        lo, hi = self._carriage_range
        for d in self.drives:
            targets += [min(max(d.carriage_mm() * 1e-3, lo), hi), d.state.angle_rad]
        self.world.reset_joints(self.gripper_id, self.drive_joints, targets)

    def _check_divergence(self) -> None:
        q = self.q_full[-4:]
        for i, (qi, lo, up) in enumerate(zip(q, self.joint_lower, self.joint_upper, strict=True)):
            if not math.isfinite(qi):
                raise SimulationDivergedError(f"diverged at t = {self.t:.3f} s: joint angle {i} is {qi}")
            viol = max(lo - qi, qi - up, 0.0)
            self.max_limit_violation_rad = max(self.max_limit_violation_rad, viol)
            if viol > JOINT_LIMIT_SLACK_RAD:
                raise SimulationDivergedError(
                    f"diverged at t = {self.t:.3f} s: joint {self._joint_label(i)} at {qi:.3f} rad is "
                    f"{viol:.2f} rad past its limits [{lo:.3f}, {up:.3f}] (allowed slack {JOINT_LIMIT_SLACK_RAD} rad)")
        js = self.world.client.getJointStates(self.gripper_id, self.finger_joints)
        for i, s in enumerate(js):
            if not math.isfinite(s[1]) or abs(s[1]) > MAX_JOINT_SPEED_RAD_S:
                raise SimulationDivergedError(
                    f"diverged at t = {self.t:.3f} s: joint {self._joint_label(i)} turns at "
                                      f"{s[1]:.1f} rad/s (limit {MAX_JOINT_SPEED_RAD_S})")
        for i, d in enumerate(self.drives):
            w = d.state.speed_rad_s
            if not math.isfinite(w) or abs(w) > MAX_SPOOL_SPEED_RATIO * d.no_load_speed_rad_s:
                raise SimulationDivergedError(
                    f"diverged at t = {self.t:.3f} s: finger {i} spool at {w} rad/s "
                                      f"(no-load {d.no_load_speed_rad_s:.2f} rad/s)")
            if not math.isfinite(d.tendon_force_n):
                raise SimulationDivergedError(
                    f"diverged at t = {self.t:.3f} s: finger {i} tendon force {d.tendon_force_n}")
        if self.rec is not None:
            pos = self.rec.pos[-1]
            if not np.all(np.isfinite(pos)):
                raise SimulationDivergedError(f"diverged at t = {self.t:.3f} s: a body pose is not finite")
            out = (np.abs(pos[:, :2]) > pbw.WORLD_HALF_EXTENT_M).any(axis=1) | (pos[:, 2] < -0.5) | (
                pos[:, 2] > pbw.WORLD_HALF_EXTENT_M)
            if out.any():
                i = int(np.argmax(out))
                raise SimulationDivergedError(
                    f"diverged at t = {self.t:.3f} s: {self.rec.names[i]} left the world at {pos[i]}")

    def _joint_label(self, i: int) -> str:
        return f"finger_{i // 2}_{_LINKS[i % 2]}_joint"

    # ---------------------------------------------------------------- state queries

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        p, q = self.world.base_pose(self.object_id)
        return np.array(p), np.array(pbw.xyzw_to_wxyz(q))

    def object_com(self) -> np.ndarray:
        """The object's centre of mass in the world [m]."""
        p, q = self.object_pose()
        assert self.object_model is not None
        w, x, y, z = q
        R = Rotation.from_quat([x, y, z, w]).as_matrix()
        return p + R @ self.object_model.com_m

    def approach_axis(self) -> np.ndarray:
        """The gripper's approach direction in the world at the start: the palm's +z (where the fingers point)."""
        w, x, y, z = self.mount_wxyz
        return Rotation.from_quat([x, y, z, w]).as_matrix()[:, 2]

    def contact_lost_s(self) -> float | None:
        """Seconds after the motor started when the fingers last lost all contact with the object
        (at the record rate); None if a finger touches at the end or none ever did."""
        if self.rec is None or not self.rec.cforce:
            return None
        touching = np.array([f.sum() > CONTACT_FORCE_N for f in self.rec.cforce])
        if touching[-1] or not touching.any():
            return None
        last = int(np.flatnonzero(touching)[-1])
        return float(self.rec.t[last + 1] - self.motor_start_t)

    def palm_pose(self) -> tuple[np.ndarray, np.ndarray]:
        p, q = self.world.base_pose(self.gripper_id)
        return np.array(p), np.array(pbw.xyzw_to_wxyz(q))

    def object_in_palm(self) -> np.ndarray:
        """Object frame origin in the palm frame [m]."""
        po, _ = self.world.base_pose(self.object_id)
        pp, qp = self.world.base_pose(self.gripper_id)
        inv_p, inv_q = self.world.client.invertTransform(pp, qp)
        rel, _ = self.world.client.multiplyTransforms(inv_p, inv_q, po, (0, 0, 0, 1))
        return np.array(rel)

    def stalled(self) -> bool:
        """Both tendons at the force limit and both spools turned less than STALL_SPEED_RATIO of
        no-load speed on average over the last STALL_HOLD_S (contacts may keep them trembling)."""
        d = self.drives[0]
        return spools_stalled(self._spool_history, self.t, [d.state.angle_rad for d in self.drives],
                              [d.tendon_force_n for d in self.drives], d.no_load_speed_rad_s, d.max_force_n)

    def fingers_in_contact(self) -> tuple[bool, bool]:
        return fingers_pressing(self.contact_forces()[0])

    def set_motor(self, command: float) -> None:
        for d in self.drives:
            d.command = float(command)

    def max_close_time_s(self) -> float:
        return close_time_limit_s(self.drives[0].mech, self.drives[0].motor)

    # ---------------------------------------------------------------- result

    def trajectory(self, trial: str, outcome: str, reason: str, metrics: dict[str, float],
                   extra_meta: dict[str, Any] | None = None) -> Trajectory:
        if self.rec is None or not self.rec.t:
            self._record()
        r = self.rec
        assert r is not None
        t = np.array(r.t)
        q_full = np.array(self.q_full).reshape(-1, 4)
        t_full = np.array(self.t_full)
        sensor = self.encoder.hold(t_full, q_full, seed=self.seed) if len(t_full) else q_full
        idx = np.clip(np.searchsorted(t_full, t - self.dt + 1e-9, side="right") - 1, 0, max(len(t_full) - 1, 0))
        sensor_rec = sensor[idx].reshape(-1, 2, 2) if len(t_full) else np.zeros((len(t), 2, 2))
        meta = {
            "design": self.design.to_dict(), "mechanism": self.mechanism,
            "object": self.object_model.name if self.object_model else None, "trial": trial, "seed": self.seed,
            "time_step_s": self.dt, "solver_iterations": self.world.solver_iterations,
            "record_period_s": RECORD_PERIOD_S, "table": "true plane (GEOM_PLANE) at z = 0",
            "object_shape": "the object's convex collision pieces, each thinned to at most "
                            f"{MAX_HULL_VERTICES} hull vertices", "physics_steps": self.steps,
            "object_hull_deviation_mm": (self.object_model.hull_deviation_m * 1e3) if self.object_model else 0.0,
            "max_joint_limit_violation_rad": self.max_limit_violation_rad,
            "pose_frame": "URDF link frame (object: mesh frame, origin at the resting base centre)",
            "engine": "pybullet", "max_tendon_force_n": self.drives[0].max_force_n, "approach": self.approach,
            "palm_start_m": [float(v) for v in self.mount_pos],
        }
        if self.verdict is not None:
            meta["verdict"] = self.verdict.to_dict()
        meta.update(extra_meta or {})
        return Trajectory(
            t_s=t, body_names=list(r.names), positions_m=np.array(r.pos), wxyz=np.array(r.quat),
            q_rad=np.array(r.q), tendon_force_n=np.array(r.force), carriage_mm=np.array(r.carriage),
            motor_speed_rad_s=np.array(r.speed), motor_current_a=np.array(r.current),
            contact_force_n=np.array(r.cforce), contact_point_m=np.array(r.cpoint),
            palm_contact_force_n=np.array(r.palm_force), sensor_q_rad=sensor_rec,
            first_contact_t_s=self.first_t.copy(), first_contact_m=self.first_p.copy(),
            outcome=outcome, reason=reason, metrics={k: float(v) for k, v in metrics.items()}, metadata=meta)


# ---------------------------------------------------------------- engine-neutral rules of the sequence


def spools_stalled(history: list[tuple[float, tuple[float, ...]]], t_s: float, angles_rad: Sequence[float] | np.ndarray,
                   forces_n: Sequence[float] | np.ndarray, no_load_speed_rad_s: float, max_force_n: float) -> bool:
    """Closing has ended: every spool turned less than STALL_SPEED_RATIO of no-load speed on average
    over the last STALL_HOLD_S while its tendon pulls at least STALL_FORCE_RATIO of the maximum.
    `history` is the caller's (t, angles) list, appended to and trimmed here."""
    history.append((t_s, tuple(angles_rad)))
    while len(history) > 1 and history[1][0] <= t_s - STALL_HOLD_S:
        history.pop(0)
    t_old, angles_old = history[0]
    if t_s - t_old < STALL_HOLD_S - 1e-9:
        return False
    return all(abs(a - a0) < STALL_SPEED_RATIO * no_load_speed_rad_s * (t_s - t_old)
               and f >= STALL_FORCE_RATIO * max_force_n
               for a, a0, f in zip(angles_rad, angles_old, forces_n, strict=True))


def close_time_limit_s(mech: Any, motor: Any) -> float:
    """The longest a closing may take: 1.5 × the free closing at no-load speed, plus 1 s."""
    return 1.5 * mech.full_closing_travel_mm() / motor.no_load_tendon_speed_mm_s + 1.0


# ---------------------------------------------------------------- trials


def _progress_slice(progress: ProgressFn | None, lo: float, hi: float) -> ProgressFn | None:
    if progress is None:
        return None
    return lambda frac: progress(lo + (hi - lo) * frac)


def _close(scene: Scene, progress: ProgressFn | None, cancel: CancelFn | None) -> tuple[str, str, dict[str, float]]:
    """Settle, run the motors until stall, classify (`studio.sim.outcome.classify`)."""
    scene.set_motor(0.0)
    c_start = scene.object_com()
    scene.run(SETTLE_S, cancel=cancel)
    c_settled = scene.object_com()
    settle_mm = float(np.linalg.norm(c_settled - c_start)) * 1e3
    scene.set_motor(1.0)
    scene.motor_start_t = scene.t
    stall_since: list[float | None] = [None]

    def stop(s: Scene) -> bool:
        if s.stalled():
            stall_since[0] = s.t
            return True
        return False

    t_max = scene.max_close_time_s()
    scene.run(t_max, stop=stop, progress=progress, cancel=cancel)
    stalled = stall_since[0] is not None
    force, _, palm = scene.contact_forces()
    d = (scene.object_com() - c_settled) * 1e3
    ev = Evidence(touched=bool(np.isfinite(scene.first_t).any()),
                  squeeze_n=(float(force[0].sum()), float(force[1].sum())),
                  approach_displacement_mm=float(d @ scene.approach_axis()), displacement_mm=float(np.linalg.norm(d)),
                  contact_lost_s=scene.contact_lost_s())
    scene.close_evidence = ev
    metrics = {"close_time_s": scene.t - scene.motor_start_t, "stalled": float(stalled), "palm_force_n": palm,
               "tendon_force_n": float(np.mean([d.tendon_force_n for d in scene.drives])),
               "settle_displacement_mm": settle_mm}
    return _verdict(scene, ev, metrics)


def _verdict(scene: Scene, ev: Evidence, metrics: dict[str, float]) -> tuple[str, str, dict[str, float]]:
    """Classify, keep the verdict on the scene, and merge its numbers into the metrics."""
    v = classify(ev)
    scene.verdict = v
    metrics.update({k: x for k, x in v.numbers.items() if x is not None})
    order = _touch_order(scene)
    reason = v.reason if v.outcome == "missed" else f"{v.reason}; first touches: {order}"
    return v.outcome, reason, metrics


def _touch_order(scene: Scene) -> str:
    items = [(scene.first_t[i, j], f"finger_{i}_{_LINKS[j]}") for i in range(2) for j in range(2)
             if np.isfinite(scene.first_t[i, j])]
    if not items:
        return "none"
    return ", ".join(f"{name} at {t - SETTLE_S:.3f} s" for t, name in sorted(items))


def _smooth(x: float) -> float:
    """0 → 1 with zero slope at both ends."""
    x = min(max(x, 0.0), 1.0)
    return 0.5 - 0.5 * math.cos(math.pi * x)


def lift_mount_offset_m(tau_s: float) -> tuple[float, float, float]:
    """Offset (x, y, z) [m] of the mount from its closing pose, `tau_s` after the lift began: a smooth
    rise of LIFT_HEIGHT_M over LIFT_S, then a figure-eight shake of SHAKE_AMPLITUDE_M at SHAKE_HZ."""
    z = LIFT_HEIGHT_M * _smooth(tau_s / LIFT_S)
    x = y = 0.0
    if LIFT_S < tau_s <= LIFT_S + SHAKE_S:
        ph = 2 * math.pi * SHAKE_HZ * (tau_s - LIFT_S)
        env = math.sin(math.pi * (tau_s - LIFT_S) / SHAKE_S)  # ramps in and out
        x = SHAKE_AMPLITUDE_M * env * math.sin(ph)
        y = SHAKE_AMPLITUDE_M * env * math.sin(2 * ph)
    return x, y, z


def lift_dropped(object_z_m: float, z0_m: float, tau_s: float, in_contact: tuple[bool, bool]) -> bool:
    """The object is falling out: no finger presses and it lags well below the rising mount."""
    return not any(in_contact) and object_z_m < z0_m + 0.5 * LIFT_HEIGHT_M * _smooth(tau_s / LIFT_S) - 0.01


def _lift(scene: Scene, progress: ProgressFn | None, cancel: CancelFn | None) -> tuple[str, str, dict[str, float]]:
    """Lift the closed gripper, shake it, hold; classify again with the lift, the slip in the palm frame and the
    squeeze at the end."""
    rel0 = scene.object_in_palm()
    z0 = float(scene.object_pose()[0][2])
    base = scene.mount_pos.copy()
    t0 = scene.t
    total = LIFT_S + SHAKE_S + HOLD_S

    def mount(s: Scene) -> None:
        x, y, z = lift_mount_offset_m(s.t - t0)
        s.world.move_anchor(s.mount, (base[0] + x, base[1] + y, base[2] + z), s.mount_wxyz, MOUNT_MAX_FORCE_N)

    scene.on_step = mount

    def stop(s: Scene) -> bool:
        if lift_dropped(float(s.object_pose()[0][2]), z0, s.t - t0, s.fingers_in_contact()):
            return s.t - t0 > LIFT_S  # let it fall a little for the replay, then stop
        return False

    scene.run(total, stop=stop, progress=progress, cancel=cancel)
    scene.on_step = None
    rel1 = scene.object_in_palm()
    slip = float(np.linalg.norm(rel1 - rel0)) * 1e3
    lifted = float(scene.object_pose()[0][2]) - z0
    force, _, _ = scene.contact_forces()
    ev0 = scene.close_evidence
    assert ev0 is not None
    ev = Evidence(touched=ev0.touched, squeeze_n=(float(force[0].sum()), float(force[1].sum())),
                  approach_displacement_mm=ev0.approach_displacement_mm, displacement_mm=ev0.displacement_mm,
                  contact_lost_s=scene.contact_lost_s(), lifted_mm=lifted * 1e3, lift_height_mm=LIFT_HEIGHT_M * 1e3,
                  slip_mm=slip)
    return _verdict(scene, ev, {})


def run_trial(design: GripperDesign, obj: Any, trial: str = "close", *, mechanism: str | None = None,
              seed: int = 0, progress: ProgressFn | None = None, cancel: CancelFn | None = None,
              approach: str = "top", solver_iterations: int | None = None, time_step_s: float | None = None,
              verify: bool = False, start: Any | None = None, engine: str = "pybullet") -> Trajectory:
    """Simulate one trial of a design on an object and return its recorded Trajectory.

    Args:
        design: the gripper design.
        obj: a HouseholdObject (library or imported mesh).
        trial: "close" (motor to stall on the object resting on the table), "lift" (close, then
            lift 100 mm and shake ±15 mm at 2 Hz), or "pick_place" (the gripper on a 6-axis arm).
        mechanism: tendon network to simulate (default: the design's).
        seed: seeds the object's placement jitter (σ = 1 mm, 1°) and the hall-sensor noise.
        progress: called with the fraction done (0..1).
        cancel: polled every 10 ms of simulated time; when it returns True, JobCancelledError is raised.
        approach: "top" (gripper pointing down, elongated objects laid on their side) or "side"
            (upright object, gripper horizontal, palm next to it: a power grasp from the side);
            close and lift only.
        solver_iterations: override the recipe's 50 constraint-solver iterations. Measured: 20
            halves the cost but let a lift diverge (a distal joint 0.37 rad past its stop), so only
            for batch work that has checked its outcomes against the recipe.
        time_step_s: override the recipe's 1 ms physics step.
        verify: rerun at half the time step and twice the solver iterations; if the outcomes differ
            the result is `marginal` with both verdicts (`studio.sim.verify`).
        start: a `studio.sim.grasp_start.GraspStart` (a planned grasp of a pool): the gripper starts
            at that pose on the object as planned, instead of the `approach` preset.

    The outcome is decided by `studio.sim.outcome.classify`; a physics that diverges during
    close or lift gives the outcome `diverged` (with the engine's reason) rather than an error.
        engine: "pybullet" (default) or "mujoco" (`studio.sim.mujoco_trial`: close and lift; the
            same Trajectory, outcome rules and replay). `time_step_s` then overrides MuJoCo's step.

    Raises:
        SimulationError: the scene could not be built (or pick_place diverged).
        JobCancelledError: `cancel` asked to stop.
    """
    if trial not in TRIALS:
        raise SimulationError(f"trial {trial!r} is unknown; choose one of: {', '.join(TRIALS)}")
    if engine not in ENGINES:
        raise SimulationError(f"engine {engine!r} is unknown; choose one of: {', '.join(ENGINES)}")
    if engine == "mujoco":
        return _run_mujoco(design, obj, trial, mechanism=mechanism, seed=seed, progress=progress, cancel=cancel,
                           approach=approach, time_step_s=time_step_s, solver_iterations=solver_iterations,
                           verify=verify, start=start)
    its = pbw.SOLVER_ITERATIONS if solver_iterations is None else int(solver_iterations)
    if its < 1:
        raise SimulationError(f"solver_iterations={its} must be at least 1")
    dt = pbw.TIME_STEP_S if time_step_s is None else float(time_step_s)
    if not 1e-5 <= dt <= 0.01:
        raise SimulationError(f"time_step_s={dt!r} is out of range; allowed: 1e-05 to 0.01 s")

    def once(step_s: float, iterations: int) -> Trajectory:
        if trial == "pick_place":
            from studio.sim.pick_place import run_pick_place

            if approach != "top" or start is not None:
                raise SimulationError("pick_place approaches from the top preset only, not "
                                      f"{'a planned grasp' if start is not None else repr(approach)}")
            return run_pick_place(design, obj, mechanism=mechanism, seed=seed, progress=progress, cancel=cancel,
                                  solver_iterations=iterations, time_step_s=step_s)
        if start is not None:
            scene = start.scene(design, obj, mechanism=mechanism, seed=seed, time_step_s=step_s,
                                solver_iterations=iterations)
        else:
            scene = Scene(design, obj, mechanism=mechanism, seed=seed, approach=approach, solver_iterations=iterations,
                          time_step_s=step_s)
        try:
            traj = _run_scene(scene, trial, progress, cancel)
            return traj if start is None else start.annotate(traj)
        finally:
            scene.close_world()

    if verify:
        from studio.sim.verify import verified

        return verified(once, dt, its)
    return once(dt, its)


def _run_mujoco(design: GripperDesign, obj: Any, trial: str, *, mechanism: str | None, seed: int,
                progress: ProgressFn | None, cancel: CancelFn | None, approach: str, time_step_s: float | None,
                solver_iterations: int | None, verify: bool, start: Any | None) -> Trajectory:
    """`run_trial` in MuJoCo (`studio.sim.mujoco_trial`), with `verify` on its own step and iterations."""
    import dataclasses

    from cad.mjcf import DEFAULT_RECIPE
    from studio.sim.mujoco_planned import run_planned_trial
    from studio.sim.mujoco_trial import run_mujoco_trial

    base = DEFAULT_RECIPE if solver_iterations is None else dataclasses.replace(
        DEFAULT_RECIPE, iterations=int(solver_iterations))
    if base.iterations < 1:
        raise SimulationError(f"solver_iterations={base.iterations} must be at least 1")

    def once(step_s: float, iterations: int) -> Trajectory:
        recipe = dataclasses.replace(base, iterations=iterations)
        if start is not None:  # a planned grasp: the pose of the pool, the object as planned
            return run_planned_trial(design, start, trial, mechanism=mechanism, seed=seed, progress=progress,
                                     cancel=cancel, recipe=recipe, time_step_s=step_s)
        return run_mujoco_trial(design, obj, trial, mechanism=mechanism, seed=seed, progress=progress, cancel=cancel,
                                approach=approach, recipe=recipe, time_step_s=step_s)

    dt = base.timestep_s if time_step_s is None else float(time_step_s)
    if verify:
        from studio.sim.verify import verified

        return verified(once, dt, base.iterations)
    return once(dt, base.iterations)


#: Closing outcomes after which a lift (or a pick) goes on.
KEPT = ("held", "caged", "pulled_in")


def _run_scene(scene: Scene, trial: str, progress: ProgressFn | None, cancel: CancelFn | None) -> Trajectory:
    """Close (and lift) in a built scene; a diverged physics becomes the verdict `diverged`."""
    try:
        p_close = _progress_slice(progress, 0.0, 0.5 if trial == "lift" else 1.0)
        outcome, reason, metrics = _close(scene, p_close, cancel)
        if trial == "lift":
            if outcome in KEPT:
                outcome, reason, more = _lift(scene, _progress_slice(progress, 0.5, 1.0), cancel)
                metrics.update(more)
            else:
                reason = f"not lifted: {reason}"
    except SimulationDivergedError as exc:
        ev = Evidence(touched=bool(np.isfinite(scene.first_t).any()), squeeze_n=(math.nan, math.nan),
                      approach_displacement_mm=math.nan, displacement_mm=math.nan, diverged=str(exc))
        outcome, reason, metrics = _verdict(scene, ev, {})
    if progress is not None:
        progress(1.0)
    return scene.trajectory(trial, outcome, reason, metrics)
