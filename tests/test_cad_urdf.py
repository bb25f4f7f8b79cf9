"""The URDF package: loads in pybullet (inertia from file) and yourdfpy, with the design's joints."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as pb
import pytest
import trimesh
import yourdfpy

from cad import layout as geo
from cad.assembly import link_poses
from cad.check import pla_mass_g
from cad.part import build_parts
from cad.urdf import write_urdf_package
from studio.design import GripperDesign

DESIGN = GripperDesign(proximal_joint_limit_deg=100.0, distal_joint_limit_deg=80.0, knuckle_length_mm=30.0)


@pytest.fixture(scope="module")
def urdf_path(tmp_path_factory):
    return write_urdf_package(DESIGN, tmp_path_factory.mktemp("urdf"), resolution="draft")


@pytest.fixture(scope="module")
def bullet(urdf_path):
    client = pb.connect(pb.DIRECT)
    body = pb.loadURDF(str(urdf_path), flags=pb.URDF_USE_INERTIA_FROM_FILE, useFixedBase=True,
                       physicsClientId=client)
    assert body >= 0
    joints = {pb.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
              for j in range(pb.getNumJoints(body, physicsClientId=client))}
    yield client, body, joints
    pb.disconnect(client)


def test_package_holds_relative_mesh_files_next_to_the_urdf(urdf_path):
    root = ET.parse(urdf_path).getroot()
    meshes = [m.get("filename") for m in root.iter("mesh")]
    assert meshes and all(not f.startswith("/") and "://" not in f for f in meshes)
    for f in meshes:
        assert (urdf_path.parent / f).is_file()
    assert {link.get("name") for link in root.iter("link")} == {"palm"} | {
        f"finger_{i}_{p}" for i in (0, 1) for p in ("knuckle", "proximal", "distal", "carriage", "spool")}


def test_every_link_collides_through_convex_pieces(urdf_path):
    root = ET.parse(urdf_path).getroot()
    for link in root.iter("link"):
        cols = link.findall("collision")
        assert cols, link.get("name")
        for col in cols:
            mesh = trimesh.load(urdf_path.parent / col.find("geometry/mesh").get("filename"), force="mesh")
            assert mesh.is_watertight and mesh.is_convex
    assert len(root.find("link[@name='finger_0_proximal']").findall("collision")) >= 3


def test_pybullet_joints_have_the_design_types_limits_and_axes(bullet):
    client, body, joints = bullet
    want = {
        "finger_{}_proximal_joint": (pb.JOINT_REVOLUTE, math.radians(DESIGN.proximal_open_stop_deg),
                                     math.radians(DESIGN.proximal_joint_limit_deg)),
        "finger_{}_distal_joint": (pb.JOINT_REVOLUTE, math.radians(DESIGN.distal_open_stop_deg),
                                   math.radians(DESIGN.distal_joint_limit_deg)),
        "finger_{}_carriage_joint": (pb.JOINT_PRISMATIC, 0.0, geo.drive(DESIGN).travel_mm * 1e-3),
    }
    for i, sign in ((0, 1.0), (1, -1.0)):
        for pattern, (kind, lo, hi) in want.items():
            info = pb.getJointInfo(body, joints[pattern.format(i)], physicsClientId=client)
            assert info[2] == kind
            assert (info[8], info[9]) == pytest.approx((lo, hi), abs=1e-7)
        for name, axis in ((f"finger_{i}_proximal_joint", (0, sign, 0)), (f"finger_{i}_distal_joint", (0, sign, 0)),
                           (f"finger_{i}_carriage_joint", (0, 0, -1)), (f"finger_{i}_spool_joint", (0, sign, 0))):
            j = joints[name]
            info = pb.getJointInfo(body, j, physicsClientId=client)
            # pybullet reports the axis in the child's inertial frame; turn it into the URDF link frame
            inertial_rot = pb.getLinkState(body, j, physicsClientId=client)[3]
            r = np.array(pb.getMatrixFromQuaternion(inertial_rot)).reshape(3, 3)
            assert r @ np.array(info[13]) == pytest.approx(axis, abs=1e-6), name
        assert pb.getJointInfo(body, joints[f"finger_{i}_knuckle_joint"], physicsClientId=client)[2] == pb.JOINT_FIXED


def test_pybullet_link_frames_follow_the_cad_forward_kinematics(bullet):
    client, body, joints = bullet
    q = np.radians([[40.0, 25.0], [70.0, 55.0]])
    for i in (0, 1):
        pb.resetJointState(body, joints[f"finger_{i}_proximal_joint"], q[i, 0], physicsClientId=client)
        pb.resetJointState(body, joints[f"finger_{i}_distal_joint"], q[i, 1], physicsClientId=client)
        pb.resetJointState(body, joints[f"finger_{i}_carriage_joint"], 0.004, physicsClientId=client)
    links = link_poses(DESIGN, q, carriage_mm=[4.0, 4.0])
    for i in (0, 1):
        for p in ("knuckle", "proximal", "distal", "carriage", "spool"):
            state = pb.getLinkState(body, joints[f"finger_{i}_{p}_joint"], computeForwardKinematics=1,
                                    physicsClientId=client)
            assert np.array(state[4]) * 1e3 == pytest.approx(links[f"finger_{i}_{p}"][:3, 3], abs=1e-4), p
            # URDF frames are gripper-aligned at q = 0; the CAD's finger-1 frames are turned about z
            r = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            turn = np.diag([-1.0, -1.0, 1.0]) if i == 1 else np.eye(3)
            assert r == pytest.approx(links[f"finger_{i}_{p}"][:3, :3] @ turn, abs=1e-6), p


def test_link_masses_and_inertias_are_those_of_the_printed_pla_parts(bullet):
    client, body, joints = bullet
    parts = build_parts(DESIGN, "draft")
    for p in ("proximal", "distal", "knuckle"):
        part = parts[p]
        want_kg = pla_mass_g(part.volume_mm3, part.manifold.surface_area(), DESIGN) * 1e-3
        dyn = pb.getDynamicsInfo(body, joints[f"finger_0_{p}_joint"], physicsClientId=client)
        assert dyn[0] == pytest.approx(want_kg, rel=1e-6)
        # principal moments of the solid shape scaled to that mass
        mesh = part.link_mesh()
        want = np.sort(np.linalg.eigvalsh(mesh.moment_inertia * want_kg / mesh.volume * 1e-6))
        assert np.sort(dyn[2]) == pytest.approx(want, rel=1e-4)
    assert pb.getDynamicsInfo(body, -1, physicsClientId=client)[0] == 0.0  # fixed base


def test_yourdfpy_loads_the_package_and_agrees_on_the_kinematics(urdf_path):
    robot = yourdfpy.URDF.load(str(urdf_path), build_collision_scene_graph=False, load_meshes=False)
    assert set(robot.actuated_joint_names) == {f"finger_{i}_{p}_joint" for i in (0, 1)
                                               for p in ("proximal", "distal", "carriage", "spool")}
    q = np.radians([[30.0, 60.0], [15.0, 45.0]])
    cfg = {f"finger_{i}_{j}_joint": q[i, k] for i in (0, 1) for k, j in enumerate(("proximal", "distal"))}
    robot.update_cfg(cfg)
    links = link_poses(DESIGN, q)
    for i in (0, 1):
        t = robot.get_transform(f"finger_{i}_distal", "palm")
        assert t[:3, 3] * 1e3 == pytest.approx(links[f"finger_{i}_distal"][:3, 3], abs=1e-6)
