"""The pybullet scene of a trial: the gripper on a movable mount (or an arm), the object on the table.

SI units, world z up, table z = 0. The gripper comes from the CAD URDF; its finger joints are
torque-driven each step by the actuation model (motor + tendon network + springs + damping),
never position-scripted; the object is a rigid body from its convex collision pieces with its own
mass and inertia. `Scene.run` advances the physics and records the replay; the trials
(`studio.sim.phases`, `studio.sim.trial`, `studio.sim.pick_place`) drive it.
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
from studio.sim.layout import MAX_HULL_VERTICES, TABLE_CLEARANCE_M, ObjectModel, start_layout
from studio.sim.outcome import CONTACT_FORCE_N, Evidence, Verdict, fingers_pressing
from studio.sim.sequence import CancelFn, close_time_limit_s, spools_stalled
from studio.sim.trajectory import Trajectory

#: Replay sampling period (the studio animates at this rate).
RECORD_PERIOD_S = 0.01
#: The mount (fixed constraint) of the gripper base.
MOUNT_MAX_FORCE_N = 500.0
#: Divergence limits.
JOINT_LIMIT_SLACK_RAD = 0.35
MAX_JOINT_SPEED_RAD_S = 200.0
MAX_SPOOL_SPEED_RATIO = 10.0

#: The two links of a finger, in joint order.
LINKS = ("proximal", "distal")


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
        palm_gap_m: side approach: the palm face this far short of the object (None: the preset).
        time_step_s: physics step (the recipe: 1 ms).
        solver_iterations: constraint-solver iterations (the recipe: 50).
    """

    def __init__(self, design: GripperDesign, obj: Any | None, *, mechanism: str | None = None, seed: int = 0,
                 gripper_pose: tuple[pbw.Vec, Sequence[float]] | None = None,
                 object_xy_m: Sequence[float] = (0.0, 0.0), jitter: bool = True, approach: str = "top",
                 time_step_s: float = pbw.TIME_STEP_S, solver_iterations: int = pbw.SOLVER_ITERATIONS,
                 palm_gap_m: float | None = None) -> None:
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
                              approach=approach, palm_gap_m=palm_gap_m)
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
                self.link_role[links[f"finger_{i}_{LINKS[j]}"]] = (i, j)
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
        return f"finger_{i // 2}_{LINKS[i % 2]}_joint"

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

