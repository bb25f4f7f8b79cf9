"""The pybullet world (the project's only pybullet import): table, gripper URDF, object, arm; SI units.

Frames: world z up, the table top is the plane z = 0. Poses cross this module's boundary as
(position_m, wxyz); pybullet's xyzw quaternions stay inside. Every body pose reported here is
the pose of the body's *URDF link frame* (for a base: the frame the URDF or the mesh is written
in, not pybullet's centre-of-mass frame), so meshes authored in those frames can be placed with
it directly.
"""

from __future__ import annotations

import contextlib
import functools
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from cad.urdf import cached_urdf_package
from studio.design import GripperDesign
from studio.errors import SimulationError
from studio.sim.stdio import quiet_c_output

with quiet_c_output():  # pybullet prints a build-time banner (on stderr) on import
    import pybullet as pb
    import pybullet_data
    from pybullet_utils.bullet_client import BulletClient

#: Physics rate. The default tendon force is tens of N (40 N driver limit, 150 N motor stall):
#: at 240 Hz such forces push joints through their stops and fling objects (docs/physics.md, the simulation recipe);
#: at 1 kHz the stiff tendon (50 N/mm, ~0.8 N·m/rad at the proximal joint) keeps ω·dt ≈ 0.25.
TIME_STEP_S = 1.0 / 1000.0
SOLVER_ITERATIONS = 50
GRAVITY_M_S2 = 9.81
#: Bullet multiplies the two bodies' coefficients; the table and arm are given 1.0 so a contact's
#: friction is exactly the finger's or the object's.
NEUTRAL_FRICTION = 1.0
SPINNING_FRICTION = 1e-3
#: Outside this box a body has left the world (divergence).
WORLD_HALF_EXTENT_M = 3.0

TORQUE_CONTROL = pb.TORQUE_CONTROL
POSITION_CONTROL = pb.POSITION_CONTROL

GRIPPER_LINK_ROLES = ("knuckle", "proximal", "distal", "carriage", "spool")
FINGER_JOINTS = ("proximal_joint", "distal_joint")

#: A point or vector: any sequence of floats or a numpy array.
Vec = Sequence[float] | np.ndarray



def xyzw_to_wxyz(q: Sequence[float]) -> tuple[float, float, float, float]:
    return (q[3], q[0], q[1], q[2])


def wxyz_to_xyzw(q: Sequence[float]) -> tuple[float, float, float, float]:
    return (q[1], q[2], q[3], q[0])


def gripper_urdf(design: GripperDesign, resolution: str = "draft") -> Path:
    """The design's URDF package in the bounded cache folder (cad.urdf), remembered for the last few
    designs of this process."""
    return _gripper_urdf(design, resolution)


@functools.lru_cache(maxsize=16)
def _gripper_urdf_cached(design: GripperDesign, resolution: str) -> Path:
    return cached_urdf_package(design, resolution)


def _gripper_urdf(design: GripperDesign, resolution: str) -> Path:
    path = _gripper_urdf_cached(design, resolution)
    if not path.is_file():  # removed from the cache folder meanwhile
        _gripper_urdf_cached.cache_clear()
        path = _gripper_urdf_cached(design, resolution)
    return path


@dataclass(frozen=True)
class BodyPose:
    position_m: np.ndarray  # (3,)
    wxyz: np.ndarray  # (4,)


class World:
    """One pybullet DIRECT client with the recipe's engine settings and a true-plane table.

    Args:
        time_step_s: fixed physics step.
        solver_iterations: constraint-solver iterations per step.
    """

    def __init__(self, time_step_s: float = TIME_STEP_S, solver_iterations: int = SOLVER_ITERATIONS) -> None:
        self.time_step_s = float(time_step_s)
        self.solver_iterations = int(solver_iterations)
        with quiet_c_output():
            self.client = BulletClient(connection_mode=pb.DIRECT)
        c = self.client
        c.setPhysicsEngineParameter(fixedTimeStep=self.time_step_s, numSolverIterations=self.solver_iterations,
                                    deterministicOverlappingPairs=1)
        c.setGravity(0, 0, -GRAVITY_M_S2)
        # A true plane: a lying cylinder rolled by itself on plane.urdf (a box); docs/physics.md.
        plane = c.createCollisionShape(pb.GEOM_PLANE)
        self.table_id = c.createMultiBody(baseMass=0, baseCollisionShapeIndex=plane)
        c.changeDynamics(self.table_id, -1, lateralFriction=NEUTRAL_FRICTION, spinningFriction=SPINNING_FRICTION,
                         rollingFriction=0.0, frictionAnchor=1)
        self._base_inertial: dict[int, tuple[Any, Any]] = {}

    def close(self) -> None:
        with contextlib.suppress(pb.error):  # already gone
            self.client.disconnect()

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------- bodies

    def load_urdf(self, path: Path | str, position_m: Vec, wxyz: Sequence[float], *,
                  fixed_base: bool = False, inertia_from_file: bool = True, self_collision: bool = False) -> int:
        flags = pb.URDF_USE_INERTIA_FROM_FILE if inertia_from_file else 0
        if self_collision:
            flags |= pb.URDF_USE_SELF_COLLISION
        try:
            body = self.client.loadURDF(str(path), basePosition=list(position_m),
                                        baseOrientation=wxyz_to_xyzw(wxyz), useFixedBase=fixed_base, flags=flags)
        except pb.error as exc:
            raise SimulationError(f"pybullet could not load the URDF {str(path)!r}: {exc}") from None
        if body < 0:
            raise SimulationError(f"pybullet could not load the URDF {str(path)!r}")
        self._remember_base_inertial(body)
        return body

    def load_data_urdf(self, relative: str, position_m: Vec, wxyz: Sequence[float], *,
                       fixed_base: bool = True) -> int:
        """A model shipped in pybullet_data (e.g. "xarm/xarm6_robot.urdf")."""
        path = Path(pybullet_data.getDataPath()) / relative
        if not path.exists():
            raise SimulationError(f"pybullet_data has no {relative!r}")
        return self.load_urdf(path, position_m, wxyz, fixed_base=fixed_base, inertia_from_file=False)

    def add_convex_body(self, pieces_m: Sequence[np.ndarray], mass_kg: float, com_m: Vec,
                        inertia_kg_m2: np.ndarray, position_m: Vec, wxyz: Sequence[float]) -> int:
        """A rigid body from convex vertex sets (body frame, m), mass, centre of mass and inertia about it.

        `inertia_kg_m2` is the 3x3 tensor about the centre of mass in the body frame; its principal
        axes set the inertial frame, so pybullet's recomputed inertia is never used.
        """
        c = self.client
        pieces = [np.asarray(p, dtype=float) for p in pieces_m]
        if not pieces:
            raise SimulationError("the object has no collision pieces")
        col = self._convex_compound(pieces)
        inertia = np.asarray(inertia_kg_m2, dtype=float)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        evals, evecs = np.linalg.eigh(0.5 * (inertia + inertia.T))
        if np.linalg.det(evecs) < 0:
            evecs[:, 2] *= -1
        principal_xyzw = [float(v) for v in Rotation.from_matrix(evecs).as_quat(canonical=True)]
        if not np.all(np.isfinite(evals)) or evals.min() <= 0 or mass_kg <= 0:
            raise SimulationError(f"the object's mass {mass_kg} kg or inertia {evals} kg m² is not positive")
        body = c.createMultiBody(baseMass=float(mass_kg), baseCollisionShapeIndex=col,
                                 baseInertialFramePosition=[float(v) for v in com_m],
                                 baseInertialFrameOrientation=principal_xyzw,
                                 basePosition=list(position_m), baseOrientation=wxyz_to_xyzw(wxyz))
        if body < 0:
            raise SimulationError("pybullet could not create the object body")
        c.changeDynamics(body, -1, localInertiaDiagonal=[float(v) for v in evals])
        self._remember_base_inertial(body)
        return body

    def _convex_compound(self, pieces: list[np.ndarray]) -> int:
        """One collision shape holding a convex hull per piece (an OBJ with one 'o' per piece)."""
        if len(pieces) == 1:
            try:
                col = self.client.createCollisionShape(pb.GEOM_MESH, vertices=pieces[0].tolist())
            except pb.error as exc:
                raise SimulationError(f"pybullet rejected the object's collision piece: {exc}") from None
        else:
            lines: list[str] = []
            base = 1
            for n, piece in enumerate(pieces):
                hull = _hull_faces(piece)
                lines.append(f"o piece_{n}")
                lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in piece]
                lines += [f"f {a + base} {b + base} {c + base}" for a, b, c in hull]
                base += len(piece)
            with tempfile.NamedTemporaryFile("w", suffix=".obj", delete=False) as fh:
                fh.write("\n".join(lines) + "\n")
                path = fh.name
            try:
                col = self.client.createCollisionShape(pb.GEOM_MESH, fileName=path)
            except pb.error as exc:
                raise SimulationError(f"pybullet rejected the object's collision pieces: {exc}") from None
            finally:
                Path(path).unlink(missing_ok=True)
        if col < 0:
            raise SimulationError("pybullet rejected the object's collision pieces")
        return col

    def add_static_box(self, half_extents_m: Sequence[float], position_m: Vec,
                       wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> int:
        """A fixed box (obstacles in tests, e.g. a stop that blocks one link)."""
        c = self.client
        col = c.createCollisionShape(pb.GEOM_BOX, halfExtents=list(half_extents_m))
        body = c.createMultiBody(baseMass=0, baseCollisionShapeIndex=col, basePosition=list(position_m),
                                 baseOrientation=wxyz_to_xyzw(wxyz))
        c.changeDynamics(body, -1, lateralFriction=NEUTRAL_FRICTION)
        self._base_inertial[body] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        return body

    def _remember_base_inertial(self, body: int) -> None:
        info = self.client.getDynamicsInfo(body, -1)
        self._base_inertial[body] = (info[3], info[4])

    def set_friction(self, body: int, links: Sequence[int], lateral: float) -> None:
        for link in links:
            self.client.changeDynamics(body, link, lateralFriction=float(lateral),
                                       spinningFriction=SPINNING_FRICTION, rollingFriction=0.0, frictionAnchor=1)

    def disable_collision(self, body_a: int, link_a: int, body_b: int, link_b: int) -> None:
        self.client.setCollisionFilterPair(body_a, body_b, link_a, link_b, 0)

    # ---------------------------------------------------------------- names and joints

    def joint_table(self, body: int) -> tuple[dict[str, int], dict[str, int], dict[int, tuple[float, float]]]:
        """(joint name -> index, child link name -> index, index -> (lower, upper) limits)."""
        joints: dict[str, int] = {}
        links: dict[str, int] = {}
        limits: dict[int, tuple[float, float]] = {}
        for j in range(self.client.getNumJoints(body)):
            info = self.client.getJointInfo(body, j)
            joints[info[1].decode()] = j
            links[info[12].decode()] = j
            limits[j] = (float(info[8]), float(info[9]))
        base_name = self.client.getBodyInfo(body)[0].decode()
        links[base_name] = -1
        return joints, links, limits

    def disable_motors(self, body: int, joints: Sequence[int]) -> None:
        """Switch off pybullet's default velocity motors so that torque control acts (docs/physics.md)."""
        self.client.setJointMotorControlArray(body, list(joints), pb.VELOCITY_CONTROL,
                                              forces=[0.0] * len(joints))

    def reset_joints(self, body: int, joints: Sequence[int], positions: Sequence[float]) -> None:
        """Set joint positions kinematically (zero speed): for links that carry no load in the model."""
        self.client.resetJointStatesMultiDof(body, list(joints), targetValues=[[float(v)] for v in positions])

    # ---------------------------------------------------------------- poses

    def base_pose(self, body: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """World pose of the base's link frame (position, xyzw), undoing the inertial offset."""
        c = self.client
        pos, orn = c.getBasePositionAndOrientation(body)
        local_pos, local_orn = self._base_inertial[body]
        inv_pos, inv_orn = c.invertTransform(local_pos, local_orn)
        return c.multiplyTransforms(pos, orn, inv_pos, inv_orn)

    def link_frames(self, body: int, links: Sequence[int]) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
        """World (position, xyzw) of each link's URDF frame; -1 is the base."""
        out: list[tuple[tuple[float, ...], tuple[float, ...]]] = []
        child = [link for link in links if link >= 0]
        states = self.client.getLinkStates(body, child, computeForwardKinematics=1) if child else []
        it = iter(states)
        for link in links:
            if link < 0:
                out.append(self.base_pose(body))
            else:
                s = next(it)
                out.append((s[4], s[5]))
        return out

    def add_fixed_anchor(self, body: int, position_m: Vec, wxyz: Sequence[float],
                         max_force_n: float) -> int:
        """A fixed constraint holding a body's base link frame at a world pose (the mount that moves it)."""
        local_pos, local_orn = self._base_inertial[body]
        inv_pos, inv_orn = self.client.invertTransform(local_pos, local_orn)
        cid = self.client.createConstraint(body, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], inv_pos, list(position_m),
                                           childFrameOrientation=wxyz_to_xyzw(wxyz),
                                           parentFrameOrientation=inv_orn)
        self.client.changeConstraint(cid, list(position_m), wxyz_to_xyzw(wxyz), maxForce=float(max_force_n))
        return cid

    def move_anchor(self, cid: int, position_m: Vec, wxyz: Sequence[float], max_force_n: float) -> None:
        self.client.changeConstraint(cid, list(position_m), wxyz_to_xyzw(wxyz), maxForce=float(max_force_n))

    def attach(self, parent: int, parent_link: int, child: int, parent_frame_pos: Sequence[float],
               parent_frame_wxyz: Sequence[float], max_force_n: float) -> int:
        """Fix a child body's base link frame to a pose in a parent link's frame (gripper on a flange)."""
        local_pos, local_orn = self._base_inertial[child]
        inv_pos, inv_orn = self.client.invertTransform(local_pos, local_orn)
        if parent_link >= 0:
            # createConstraint's parent frame is the link's centre-of-mass frame
            info = self.client.getDynamicsInfo(parent, parent_link)
            com_pos, com_orn = self.client.invertTransform(info[3], info[4])
            pos, orn = self.client.multiplyTransforms(com_pos, com_orn, list(parent_frame_pos),
                                                      wxyz_to_xyzw(parent_frame_wxyz))
        else:
            pos, orn = list(parent_frame_pos), wxyz_to_xyzw(parent_frame_wxyz)
        cid = self.client.createConstraint(parent, parent_link, child, -1, pb.JOINT_FIXED, [0, 0, 0],
                                           pos, inv_pos, parentFrameOrientation=orn,
                                           childFrameOrientation=inv_orn)
        self.client.changeConstraint(cid, maxForce=float(max_force_n))
        return cid


def _hull_faces(points: np.ndarray) -> np.ndarray:
    """Triangles of the convex hull of a point set (pybullet hulls each OBJ object anyway)."""
    try:
        return np.asarray(ConvexHull(points).simplices)
    except Exception as exc:  # qhull: flat or degenerate piece
        raise SimulationError(f"an object collision piece is degenerate (flat or too few points): {exc}") from None
