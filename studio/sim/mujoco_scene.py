"""The MuJoCo world of a trial (with `mujoco_trial`, the only modules that import mujoco); SI, world z up.

The gripper is the design's MJCF (`cad.mjcf`: native tendons, spring joints, the gearmotor as an
actuator on the spool), without its visual meshes; the palm is a mocap body placed and moved
kinematically (pybullet's mount is a 500 N constraint instead). The table is a plane at z = 0 and
the object a free body from the same thinned convex pieces, mass and inertia as in pybullet
(`studio.sim.layout`), placed by the same `start_layout` with the same seeded jitter. Poses are
world poses of the URDF/MJCF link frames (wxyz), so a MuJoCo trajectory replays with the same meshes.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from cad.mjcf import DEFAULT_RECIPE, MODEL_FILE, Recipe
from studio.cache import BoundedCache
from studio.design import MECHANISMS, GripperDesign
from studio.errors import JobCancelledError, SimulationDivergedError, SimulationError
from studio.gearmotor import SpoolDynamics
from studio.mechanism import FingerMechanism, MotorModel
from studio.sensors import HallEncoder
from studio.sim.layout import MAX_HULL_VERTICES, start_layout
from studio.sim.mujoco_record import Records
from studio.sim.mujoco_xml import CONTACT_SOLREF, add_scene, gripper_files
from studio.sim.outcome import Evidence, Verdict
from studio.sim.trajectory import Trajectory

#: Replay sampling period; the first touches are looked for at this period too.
RECORD_PERIOD_S = 0.01
TABLE_CLEARANCE_M = 0.008
WORLD_HALF_EXTENT_M = 3.0
JOINT_LIMIT_SLACK_RAD = 0.35
MAX_JOINT_SPEED_RAD_S = 200.0
_LINKS = ("proximal", "distal")
PALM_CODE = 4  # `_pair_code_list` of an object contact with the palm or a knuckle (0..3: the finger links)
_ROLES = ("knuckle", "proximal", "distal", "carriage", "spool")


class MjScene:
    """A MuJoCo world with the gripper on a mocap mount and the object on the table.

    Args:
        design: the gripper design.
        obj: a HouseholdObject, or None for free-air trials.
        mechanism: tendon network (default: the design's).
        seed: seeds the placement jitter (the same draws as pybullet's scene) and the sensor noise.
        approach: "top" or "side" (see `studio.sim.layout.start_layout`).
        palm_gap_m: side approach: the palm face this far short of the object (None: the preset).
        recipe: integrator, step and solver (`cad.mjcf.Recipe`); `time_step_s` overrides its step.
        gripper_pose: (position_m, wxyz) of the palm frame (a planned grasp); default from `start_layout`.
    """

    def __init__(self, design: GripperDesign, obj: Any | None, *, mechanism: str | None = None, seed: int = 0,
                 approach: str = "top", recipe: Recipe = DEFAULT_RECIPE, time_step_s: float | None = None,
                 object_xy_m: Sequence[float] = (0.0, 0.0), jitter: bool = True,
                 gripper_pose: tuple[Sequence[float] | np.ndarray, Sequence[float]] | None = None,
                 palm_gap_m: float | None = None) -> None:
        self.design = design
        self.mechanism = mechanism or design.mechanism
        if self.mechanism not in MECHANISMS:
            raise SimulationError(f"mechanism {self.mechanism!r} is unknown; choose one of: {', '.join(MECHANISMS)}")
        if time_step_s is not None:
            recipe = replace(recipe, timestep_s=float(time_step_s),
                             limit_timeconst_s=max(recipe.limit_timeconst_s, 2.0 * float(time_step_s)))
        self.recipe = recipe
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.approach = approach
        layout = start_layout(design, obj, object_xy_m=object_xy_m, rng=self.rng if jitter else None,
                              approach=approach, palm_gap_m=palm_gap_m)
        self.layout = layout
        self.object_model = layout.object_model
        files = gripper_files(design, self.mechanism, recipe)
        root = ET.fromstring(files[MODEL_FILE])
        add_scene(root, self.object_model, layout.object_position_m, layout.object_wxyz, recipe.object_margin_m)
        self.model = _compiled(files, ET.tostring(root, encoding="unicode"))
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        self._index_model()
        self.data.qpos[self._q_adr] = np.tile(design.open_stops_rad, 2)  # the fingers start on their open stops
        pose = gripper_pose if gripper_pose is not None else (layout.palm_position_m, layout.palm_wxyz)
        self.mount_pos = np.array(pose[0], dtype=float)
        self.mount_wxyz = tuple(float(v) for v in pose[1])
        self._palm_qadr = int(self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT,
                                                                       "palm_free")])
        self.place_mount(self.mount_pos, move_palm=True)
        if gripper_pose is None:
            self._clear_the_table()
        else:
            mujoco.mj_forward(self.model, self.data)
        self.mech = FingerMechanism.from_design(design, self.mechanism)
        self.motor = MotorModel.from_design(design)
        self.spool = SpoolDynamics.from_design(design)
        self.max_force_n = self.spool.torque_limit_nm / (design.spool_radius_mm * 1e-3)
        self.encoder = HallEncoder.from_design(design)
        self.t = 0.0
        self.steps = 0
        self.on_step: Callable[[MjScene], None] | None = None
        self._mount_path: tuple[Callable[[float], Sequence[float]], np.ndarray, float] | None = None
        self.first_t = np.full((2, 2), np.nan)
        self.first_p = np.full((2, 2, 3), np.nan)
        self._untouched = True  # a finger link has not touched the object yet
        self.max_limit_violation_rad = 0.0
        nb = len(self.body_names)
        #: the raw state at every record instant (RECORD_PERIOD_S); `trajectory` derives the rest
        self.records = Records({"t_s": (), "positions_m": (nb, 3), "wxyz": (nb, 4), "q_rad": (4,), "spool_q_rad": (2,),
                                "spool_v_rad_s": (2,), "tendon_length_m": (2,), "actuator_force": (2,),
                                "contact_force_n": (2, 2), "contact_point_m": (2, 2, 3),
                                "palm_contact_force_n": ()})
        #: the joint angles at every sensor period (the hall encoders' input)
        self.sensor_records = Records({"t_s": (), "q_rad": (4,)}, rows=1024)
        self.close_evidence: Evidence | None = None  # what the closing showed (the lift classifies on it)
        self.verdict: Verdict | None = None  # the classifier's last verdict (in the trajectory's metadata)

    # ---------------------------------------------------------------- setup

    def _index_model(self) -> None:
        m = self.model

        def jid(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)

        def bid(name: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)

        names = ["palm"] + [f"finger_{i}_{r}" for i in (0, 1) for r in _ROLES]
        self.body_names = names + (["object"] if self.object_model is not None else [])
        self._body_ids = np.array([bid(n) for n in self.body_names])
        joints = [f"finger_{i}_{link}_joint" for i in (0, 1) for link in _LINKS]
        self._q_adr = np.array([m.jnt_qposadr[jid(n)] for n in joints])
        self._v_adr = np.array([m.jnt_dofadr[jid(n)] for n in joints])
        self._q_lo = [float(m.jnt_range[jid(n)][0]) for n in joints]  # the open stops
        self._q_hi = [float(m.jnt_range[jid(n)][1]) for n in joints]
        spools = [jid(f"finger_{i}_spool_joint") for i in (0, 1)]
        self._spool_q = np.array([m.jnt_qposadr[j] for j in spools])
        self._spool_v = np.array([m.jnt_dofadr[j] for j in spools])
        self._tendon = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, f"finger_{i}_tendon")
                                 for i in (0, 1)])
        # the motor tendon's length where it is just taut (at the open stops, spool unwound)
        self._tendon_rest_m = np.array(m.tendon_lengthspring[self._tendon, 0])
        self._carriage = [(bid(f"finger_{i}_knuckle"), np.array(m.body_pos[bid(f"finger_{i}_carriage")]))
                          for i in (0, 1)]
        # body -> (finger, link) for phalanges; palm and knuckles apart
        self._role = np.full(m.nbody, -1)
        for i in (0, 1):
            for j, link in enumerate(_LINKS):
                self._role[bid(f"finger_{i}_{link}")] = 2 * i + j
        self._is_palm = np.zeros(m.nbody, dtype=bool)
        self._is_palm[[bid("palm"), bid("finger_0_knuckle"), bid("finger_1_knuckle")]] = True
        self._elliptic = m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        self._geom_body = np.array(m.geom_bodyid)
        self._buf = np.zeros(6)
        self._forces: tuple[np.ndarray, np.ndarray, float] | None = None
        self._forces_at = -1
        self._object_body = bid("object") if self.object_model is not None else -2
        #: the object's body id (−2 in a free-air scene) and which bodies belong to the gripper
        self.object_body_id = self._object_body
        self.gripper_body_ids = self._body_ids[:11]  # palm first, then each finger's five parts
        self.gripper_body_mask = np.zeros(m.nbody, dtype=bool)
        self.gripper_body_mask[self.gripper_body_ids] = True
        # [object geom, phalanx geom] -> the phalanx's role, −1 for every other pair
        geom_object_role = np.full((m.ngeom, m.ngeom), -1, dtype=int)
        on_object = self._geom_body == self._object_body
        roles = self._role[self._geom_body]
        geom_object_role[np.ix_(on_object, roles >= 0)] = roles[roles >= 0][None, :]
        # the same, symmetric and flat (index g1·ngeom + g2), for the roles not touched yet
        pair_link = np.maximum(geom_object_role, geom_object_role.T).ravel()
        self._untouched_list: list[int] = pair_link.tolist()
        self._ngeom = int(m.ngeom)
        self._no_point = np.full((2, 2, 3), np.nan)
        palm_geom = self._is_palm[self._geom_body]
        pair_palm = np.outer(on_object, palm_geom)
        on_palm = (pair_palm | pair_palm.T).ravel()  # object against palm or knuckle
        self._pair_code_list: list[int] = np.where(pair_link >= 0, pair_link,
                                                   np.where(on_palm, PALM_CODE, -1)).tolist()
        self._gripper_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] not in (0, self._object_body)
                               and m.geom_contype[g] and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]

    def place_mount(self, position_m: np.ndarray, *, move_palm: bool = False) -> None:
        """Put the mount (and, before the trial starts, the palm itself) at a world position."""
        self.data.mocap_pos[0] = position_m
        self.data.mocap_quat[0] = self.mount_wxyz
        if move_palm:
            a = self._palm_qadr
            self.data.qpos[a:a + 3] = position_m
            self.data.qpos[a + 3:a + 7] = self.mount_wxyz

    def _clear_the_table(self) -> None:
        """Raise the mount if any gripper collision piece starts below the table (e.g. the side approach)."""
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        lowest = math.inf
        for g in self._gripper_geoms:
            mesh = m.geom_dataid[g]
            adr, n = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
            v = m.mesh_vert[adr:adr + n] @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
            lowest = min(lowest, float(v[:, 2].min()))
        if lowest < TABLE_CLEARANCE_M:
            self.mount_pos[2] += TABLE_CLEARANCE_M - lowest
            self.place_mount(self.mount_pos, move_palm=True)
            mujoco.mj_forward(m, d)

    # ---------------------------------------------------------------- the loop

    def set_motor(self, command: float) -> None:
        self.data.ctrl[:] = float(command)

    def run(self, duration_s: float, *, stop: Callable[[MjScene], bool] | None = None,
            progress: Callable[[float], None] | None = None, cancel: Callable[[], bool] | None = None) -> None:
        """Advance for up to `duration_s` (or until `stop` says so at a record instant).

        Without a per-step callback the steps between record instants run inside MuJoCo
        (`mj_step(nstep=…)`); the joint angles are kept at every record instant and at every
        sensor period.
        """
        m, d = self.model, self.data
        n = int(round(duration_s / self.dt))
        rec_every = max(int(round(RECORD_PERIOD_S / self.dt)), 1)
        # chunks no longer than a sensor period, ending on every record instant
        sub = max(int(1.0 / (self.encoder.rate_hz * self.dt) + 1e-9), 1)
        sensor = self.sensor_records
        done = 0
        while done < n:
            to_record = rec_every - self.steps % rec_every
            chunk = min(sub, n - done, to_record)
            if self._mount_path is not None:
                self._follow_mount(chunk)
            elif self.on_step is None:
                mujoco.mj_step(m, d, nstep=chunk)
            else:
                for _ in range(chunk):
                    self.on_step(self)
                    mujoco.mj_step(m, d)
            done += chunk
            self.steps += chunk
            self.t = self.steps * self.dt
            k = sensor.append()
            sensor.buf["t_s"][k] = self.t
            d.qpos.take(self._q_adr, out=sensor.buf["q_rad"][k])
            if self._untouched and d.ncon:
                self._note_first_contacts()
            if self.steps % rec_every == 0:
                self._record()
                self._check_divergence()
                if progress is not None:
                    progress(done / n)
                if cancel is not None and cancel():
                    raise JobCancelledError(f"trial cancelled at t = {self.t:.3f} s")
                if stop is not None and stop(self):
                    return

    def follow_mount(self, path: Callable[[float], Sequence[float]] | None, t0_s: float = 0.0) -> None:
        """Move the mount along `path(t - t0_s)` (an (x, y, z) offset [m] from where it is now) at every
        step of the following `run`s; None stops it."""
        self._mount_path = None if path is None else (path, self.mount_pos.copy(), float(t0_s))

    def _follow_mount(self, steps: int) -> None:
        """`steps` physics steps with the mount placed on its path before each (at the step's end time)."""
        assert self._mount_path is not None
        path, base, t0 = self._mount_path
        m, d, dt = self.model, self.data, self.dt
        mount = d.mocap_pos[0]
        for _ in range(steps):
            x, y, z = path(self.t + dt - t0)
            mount[0], mount[1], mount[2] = base[0] + x, base[1] + y, base[2] + z
            self.t += dt  # the per-step clock inside a chunk (`run` sets it exactly after the chunk)
            mujoco.mj_step(m, d)

    def _object_contacts(self) -> tuple[Any, np.ndarray, np.ndarray]:
        """(the contact list, indices of the contacts with the object, the other body of each)."""
        contact = self.data.contact
        bodies = self._geom_body[contact.geom]
        on_object = bodies == self._object_body
        idx = np.nonzero(on_object[:, 0] | on_object[:, 1])[0]
        other = np.where(on_object[idx, 0], bodies[idx, 1], bodies[idx, 0])
        return contact, idx, other

    def _note_first_contacts(self) -> None:
        contact = self.data.contact
        # role of a phalanx not touched yet in each contact with the object (−1: none); one lookup per
        # contact, in plain Python: a few numpy calls cost more than the handful of contacts
        roles, ng = self._untouched_list, self._ngeom
        new = [(k, r) for k, (a, b) in enumerate(contact.geom.tolist()) if (r := roles[a * ng + b]) >= 0]
        if not new:
            return
        dist, active, pos = contact.dist.tolist(), contact.includemargin.tolist(), contact.pos  # within its margin
        touched = set()
        for k, role in new:
            i, j = divmod(role, 2)
            if math.isnan(self.first_t[i, j]) and dist[k] < active[k]:
                self.first_t[i, j] = self.t
                self.first_p[i, j] = pos[k]
                touched.add(role)
        if touched:  # those links are no longer looked for
            self._untouched = bool(np.isnan(self.first_t).any())
            self._untouched_list = [-1 if r in touched else r for r in roles]

    def contact_forces(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Summed normal force per finger link, force-weighted contact point, palm+knuckle force.

        Computed once per physics step (the lift's stop test and the recorder both ask). The contacts
        are looked up and the few that count summed in plain Python, in contact order: a numpy call
        costs more than the handful of contacts it would vectorise."""
        if self._forces_at == self.steps and self._forces is not None:
            return self._forces
        force = np.zeros((2, 2))
        point = self._no_point.copy()
        palm = 0.0
        if self.data.ncon:
            contact = self.data.contact
            codes, ng = self._pair_code_list, self._ngeom  # per contact: its link 0..3, 4 palm, −1 neither
            hits = [(k, c) for k, (a, b) in enumerate(contact.geom.tolist()) if (c := codes[a * ng + b]) >= 0]
            if hits:
                fn = self._normal_forces(contact, [k for k, _ in hits])
                pos = contact.pos.tolist()
                per = [0.0] * 4
                mom = [[0.0, 0.0, 0.0] for _ in range(4)]
                on_palm = []
                for (k, r), f in zip(hits, fn, strict=True):
                    if r == PALM_CODE:
                        on_palm.append(f)
                        continue
                    per[r] += f
                    m, p = mom[r], pos[k]
                    m[0] += p[0] * f
                    m[1] += p[1] * f
                    m[2] += p[2] * f
                force[:] = np.reshape(per, (2, 2))
                flat = point.reshape(4, 3)
                for r in range(4):
                    if per[r] > 0:
                        flat[r] = np.divide(mom[r], per[r])
                if on_palm:
                    palm = float(np.sum(on_palm))  # numpy's summation, as before
        self._forces, self._forces_at = (force, point, palm), self.steps
        return self._forces

    def _normal_forces(self, contact: Any, idx: list[int]) -> list[float]:
        """Normal force of the given contacts: the first constraint row of an elliptic cone."""
        if self._elliptic:
            adr, ef = contact.efc_address.tolist(), self.data.efc_force
            return [float(ef[a]) if (a := adr[k]) >= 0 else 0.0 for k in idx]
        out = []
        for k in idx:
            mujoco.mj_contactForce(self.model, self.data, k, self._buf)
            out.append(float(self._buf[0]))
        return out

    # ---------------------------------------------------------------- drive state

    def tendon_forces_n(self) -> np.ndarray:
        """Motor-tendon tension per finger: the tendon spring's pull (its length below its length at the open stops)."""
        length = self.data.ten_length[self._tendon]
        return self.design.tendon_stiffness_n_per_mm * 1e3 * np.maximum(self._tendon_rest_m - length, 0.0)

    def spool_angles_rad(self) -> np.ndarray:
        return np.array(self.data.qpos[self._spool_q])

    def spool_speeds_rad_s(self) -> np.ndarray:
        return np.array(self.data.qvel[self._spool_v])

    # ---------------------------------------------------------------- records and checks

    def _record(self) -> None:
        """Write the raw state of this instant into `records`; `trajectory` derives the rest at once."""
        d, rec = self.data, self.records
        cf, cp, palm = self.contact_forces()
        k = rec.append()
        b = rec.buf
        b["t_s"][k] = self.t
        d.xpos.take(self._body_ids, axis=0, out=b["positions_m"][k])
        d.xquat.take(self._body_ids, axis=0, out=b["wxyz"][k])
        d.qpos.take(self._q_adr, out=b["q_rad"][k])
        d.qpos.take(self._spool_q, out=b["spool_q_rad"][k])
        d.qvel.take(self._spool_v, out=b["spool_v_rad_s"][k])
        d.ten_length.take(self._tendon, out=b["tendon_length_m"][k])
        b["actuator_force"][k] = d.actuator_force[:2]
        b["contact_force_n"][k] = cf
        b["contact_point_m"][k] = cp
        b["palm_contact_force_n"][k] = palm

    def _check_divergence(self) -> None:
        d = self.data
        k = len(self.records) - 1
        pos, q = self.records.buf["positions_m"][k], self.records.buf["q_rad"][k]
        qd = d.qvel[self._v_adr].tolist()
        # a sum is NaN or infinite if any term is (it could also overflow, which only a blown-up state reaches)
        if not math.isfinite(float(d.qvel.sum()) + float(pos.sum())):
            raise SimulationDivergedError(f"diverged at t = {self.t:.3f} s: a MuJoCo state is not finite")
        viol = [max(lo - x, x - hi) for x, lo, hi in zip(q.tolist(), self._q_lo, self._q_hi, strict=True)]
        worst = max(viol)
        if worst > self.max_limit_violation_rad:
            self.max_limit_violation_rad = worst
        if worst > JOINT_LIMIT_SLACK_RAD:
            k = int(np.argmax(viol))
            raise SimulationDivergedError(f"diverged at t = {self.t:.3f} s: joint "
                                          f"finger_{k // 2}_{_LINKS[k % 2]}_joint at "
                                          f"{q[k]:.3f} rad is {viol[k]:.2f} rad past its limits "
                                          f"[{self._q_lo[k]:.3f}, {self._q_hi[k]:.3f}] "
                                          f"(allowed slack {JOINT_LIMIT_SLACK_RAD} rad)")
        if max(max(qd), -min(qd)) > MAX_JOINT_SPEED_RAD_S:
            k = int(np.argmax(np.abs(qd)))
            raise SimulationDivergedError(f"diverged at t = {self.t:.3f} s: joint "
                                          f"finger_{k // 2}_{_LINKS[k % 2]}_joint "
                                          f"turns at {qd[k]:.1f} rad/s (limit {MAX_JOINT_SPEED_RAD_S})")
        hi, lo = float(pos.max()), float(pos.min())
        if hi > WORLD_HALF_EXTENT_M or lo < -WORLD_HALF_EXTENT_M or (lo < -0.5 and pos[:, 2].min() < -0.5):
            out = (np.abs(pos) > WORLD_HALF_EXTENT_M).any(axis=1) | (pos[:, 2] < -0.5)
            i = int(np.argmax(out))
            raise SimulationDivergedError(f"diverged at t = {self.t:.3f} s: {self.body_names[i]} left the world "
                                          f"at {pos[i]}")

    # ---------------------------------------------------------------- state queries

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        b = self._object_body
        return np.array(self.data.xpos[b]), np.array(self.data.xquat[b])

    def object_in_palm(self) -> np.ndarray:
        """Object frame origin in the palm frame [m]."""
        p = self.data.xpos[self._object_body] - self.data.xpos[self._body_ids[0]]
        return self.data.xmat[self._body_ids[0]].reshape(3, 3).T @ p

    # ---------------------------------------------------------------- result

    def _recorded_series(self) -> dict[str, np.ndarray]:
        """The Trajectory's arrays from the raw records (drive quantities as in `studio.sim.actuation`)."""
        if not len(self.records):
            self._record()
        col = self.records.column
        t, q, spool_q, spool_v, ten_len, act = (np.array(col(k)) for k in (
            "t_s", "q_rad", "spool_q_rad", "spool_v_rad_s", "tendon_length_m", "actuator_force"))
        pos, quat = np.array(col("positions_m")), np.array(col("wxyz"))
        kt = self.design.tendon_stiffness_n_per_mm
        force = kt * 1e3 * np.maximum(self._tendon_rest_m - ten_len, 0.0)
        carriage = self.design.spool_radius_mm * spool_q - force / kt
        for i, (_, local) in enumerate(self._carriage):
            b, k = 1 + 5 * i + 3, 1 + 5 * i
            rot = wxyz_matrices(quat[:, k])
            offset = local[None, :] - np.outer(carriage[:, i] * 1e-3, (0.0, 0.0, 1.0))
            pos[:, b] = pos[:, k] + np.einsum("tij,tj->ti", rot, offset)
            quat[:, b] = quat[:, k]
        torque_nmm = np.abs(act - self.spool.gearbox_damping_nms_per_rad * spool_v) * 1e3
        current = np.vectorize(self.motor.current_a)(torque_nmm) if torque_nmm.size else torque_nmm
        return {"t_s": t, "positions_m": pos, "wxyz": quat, "q_rad": q.reshape(-1, 2, 2), "tendon_force_n": force,
                "carriage_mm": carriage, "motor_speed_rad_s": spool_v, "motor_current_a": current,
                **{k: np.array(col(k)) for k in ("contact_force_n", "contact_point_m", "palm_contact_force_n")}}

    def trajectory(self, trial: str, outcome: str, reason: str, metrics: dict[str, float]) -> Trajectory:
        series = self._recorded_series()
        t = series["t_s"]
        q_t = np.array(self.sensor_records.column("t_s"))
        if len(q_t):
            sensor = self.encoder.hold(q_t, np.array(self.sensor_records.column("q_rad")), seed=self.seed)
            idx = np.clip(np.searchsorted(q_t, t + 1e-9, side="right") - 1, 0, len(q_t) - 1)
            sensor_rec = sensor[idx].reshape(-1, 2, 2)
        else:
            sensor_rec = series["q_rad"].copy()
        return Trajectory(body_names=list(self.body_names), sensor_q_rad=sensor_rec,
                          first_contact_t_s=self.first_t.copy(), first_contact_m=self.first_p.copy(),
                          outcome=outcome, reason=reason, metrics={k: float(v) for k, v in metrics.items()},
                          metadata={**self._metadata(trial),
                                    **({"verdict": self.verdict.to_dict()} if self.verdict is not None else {})},
                          **series)

    def _metadata(self, trial: str) -> dict[str, Any]:
        rc = self.recipe
        return {
            "engine": "mujoco", "mujoco_version": mujoco.__version__,
            "design": self.design.to_dict(), "mechanism": self.mechanism,
            "object": self.object_model.name if self.object_model else None, "trial": trial, "seed": self.seed,
            "time_step_s": self.dt, "solver_iterations": rc.iterations,
            "recipe": {"integrator": rc.integrator, "solver": rc.solver, "cone": rc.cone, "impratio": rc.impratio,
                       "noslip_iterations": rc.noslip_iterations, "tolerance": rc.tolerance,
                       "contact_solref": list(CONTACT_SOLREF), "limit_timeconst_s": rc.limit_timeconst_s,
                       "gripper_margin_m": rc.gripper_margin_m, "object_margin_m": rc.object_margin_m},
            "record_period_s": RECORD_PERIOD_S, "table": "MuJoCo plane at z = 0",
            "object_shape": "the object's convex collision pieces, each thinned to at most "
                            f"{MAX_HULL_VERTICES} hull vertices", "physics_steps": self.steps,
            "object_hull_deviation_mm": (self.object_model.hull_deviation_m * 1e3) if self.object_model else 0.0,
            "max_joint_limit_violation_rad": self.max_limit_violation_rad,
            "pose_frame": "MJCF body frame = URDF link frame (object: mesh frame, origin at the resting base centre)",
            "max_tendon_force_n": self.max_force_n, "approach": self.approach,
            "palm_start_m": [float(v) for v in self.mount_pos],
        }


#: Compiled scenes by their MJCF text and meshes: the grasps of one object planned for one design
#: compile to the same model, and a scene never writes to its model (each has its own MjData).
_COMPILED: BoundedCache[tuple[str, tuple[tuple[str, int], ...]], Any] = BoundedCache(8)


def _compiled(files: dict[str, bytes], xml: str) -> Any:
    """The MjModel of a scene's MJCF text with the gripper package's meshes, compiled once."""
    assets = {k: v for k, v in files.items() if k != MODEL_FILE}
    key = (xml, tuple(sorted((k, hash(v)) for k, v in assets.items())))

    def compile_scene() -> Any:
        try:
            return mujoco.MjModel.from_xml_string(xml, assets)
        except ValueError as exc:
            raise SimulationError(f"MuJoCo could not compile the scene: {exc}") from None

    return _COMPILED.get_or_make(key, compile_scene)


def wxyz_matrices(q: np.ndarray) -> np.ndarray:
    """(T, 4) unit quaternions wxyz to (T, 3, 3) rotation matrices (scipy's Rotation)."""
    return Rotation.from_quat(np.asarray(q, dtype=float), scalar_first=True).as_matrix()
