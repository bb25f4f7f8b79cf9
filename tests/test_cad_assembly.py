"""Forward kinematics of the posed parts and the collision check over the joint range."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cad import layout as geo
from cad.assembly import INSTANCES, assemble, check_collisions, fingertips_mm, link_poses
from cad.part import build_parts, link_T_print
from cad.primitive import rot_z
from studio.design import GripperDesign
from studio.errors import GeometryError
from studio.planar import FingerGeometry


@pytest.fixture(scope="module")
def design() -> GripperDesign:
    return GripperDesign()


def test_instances_cover_both_fingers_and_the_palm_with_the_six_part_names():
    assert set(INSTANCES.values()) == {"palm", "knuckle", "proximal", "distal", "carriage", "spool"}
    assert len(INSTANCES) == 11
    for p in ("knuckle", "proximal", "distal", "carriage", "spool"):
        assert INSTANCES[f"finger_0_{p}"] == INSTANCES[f"finger_1_{p}"] == p


@pytest.mark.parametrize("seed", range(4))
def test_forward_kinematics_agrees_with_the_planar_finger_geometry(design, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(0, 1, (2, 2)) * np.radians([design.proximal_joint_limit_deg, design.distal_joint_limit_deg])
    links = link_poses(design, q)
    tips = fingertips_mm(design, q)
    for i in (0, 1):
        j1, j2, tip = FingerGeometry.from_design(design, i).joints(q[i])
        assert links[f"finger_{i}_proximal"][[0, 2], 3] == pytest.approx(j1, abs=1e-9)
        assert links[f"finger_{i}_distal"][[0, 2], 3] == pytest.approx(j2, abs=1e-9)
        assert tips[i][[0, 2]] == pytest.approx(tip, abs=1e-9)
        assert abs(tips[i][1]) < 1e-9  # the closing plane is y = 0


def test_finger_one_is_finger_zero_turned_half_a_turn_about_z(design):
    q = np.radians([[35.0, 50.0], [35.0, 50.0]])
    poses = assemble(design, q, carriage_mm=[3.0, 3.0], spool_rad=[0.4, 0.4])
    for p in ("knuckle", "proximal", "distal", "carriage", "spool"):
        assert poses[f"finger_1_{p}"] == pytest.approx(rot_z(math.pi) @ poses[f"finger_0_{p}"], abs=1e-9)


def test_assembled_meshes_are_the_print_meshes_under_the_pose(design):
    parts = build_parts(design, "draft")
    q = np.radians([[20.0, 30.0], [10.0, 60.0]])
    poses = assemble(design, q)
    links = link_poses(design, q)
    for name, part in INSTANCES.items():
        assert poses[name] == pytest.approx(links[name] @ parts[part].link_T_print, abs=1e-9)
        assert parts[part].link_T_print == pytest.approx(link_T_print(design, part), abs=1e-12)
    # the open palm face is z = 0, fingers above it, palm below it
    palm = parts["palm"].mesh.copy()
    palm.apply_transform(poses["palm"])
    assert palm.bounds[1][2] == pytest.approx(0.0, abs=1e-6)
    knuckle = parts["knuckle"].mesh.copy()
    knuckle.apply_transform(poses["finger_0_knuckle"])
    assert knuckle.bounds[0][2] == pytest.approx(0.0, abs=1e-6)
    assert knuckle.bounds.mean(axis=0)[0] == pytest.approx(-design.palm_width_mm / 2, abs=1.6)


def test_carriage_slides_towards_the_palm_and_spool_winds_about_its_axis(design):
    q = np.zeros((2, 2))
    open_ = assemble(design, q)
    moved = assemble(design, q, carriage_mm=[5.0, 2.0], spool_rad=[math.pi / 2, 0.0])
    assert (moved["finger_0_carriage"] - open_["finger_0_carriage"])[:3, 3] == pytest.approx([0, 0, -5.0])
    assert (moved["finger_1_carriage"] - open_["finger_1_carriage"])[:3, 3] == pytest.approx([0, 0, -2.0])
    links = link_poses(design, q, spool_rad=[math.pi / 2, 0.0])
    # a quarter turn carries the drum's tendon point (+x) down to -z: winding pulls the tendon in
    assert links["finger_0_spool"][:3, :3] @ np.array([1.0, 0, 0]) == pytest.approx([0, 0, -1.0], abs=1e-12)
    assert links["finger_0_spool"][:3, 3] == pytest.approx(
        np.array(geo.drive(design).spool_centre) + [-design.palm_width_mm / 2, 0, 0])


def test_bad_joint_array_is_refused_with_the_expected_shape(design):
    with pytest.raises(GeometryError, match=r"q_rad .*\(2, 2\)"):
        assemble(design, np.zeros(3))
    with pytest.raises(GeometryError, match="finite"):
        assemble(design, np.full((2, 2), np.nan))


def test_open_gripper_is_collision_free_and_full_flexion_folds_fingers_into_each_other(design):
    report = check_collisions(design, num_angles=3)
    assert report.colliding_at((0.0, 0.0)) == []
    full = report.colliding_at((design.proximal_joint_limit_deg, design.distal_joint_limit_deg))
    assert full, report.message()
    assert "hits" in report.message()
    bodies = {b for h in full for b in (h.a, h.b)}
    assert bodies & {"finger_0_distal", "finger_1_distal"}


def test_short_fingers_with_small_limits_never_collide():
    design = GripperDesign(proximal_length_mm=45.0, distal_length_mm=25.0, proximal_joint_limit_deg=40.0,
                           distal_joint_limit_deg=40.0, palm_width_mm=140.0)
    report = check_collisions(design, num_angles=3)
    assert not report.collides, report.message()
    assert report.message().startswith("no collisions")


@pytest.mark.parametrize("design", [
    GripperDesign(),
    GripperDesign(knuckle_length_mm=25.0, link_thickness_mm=26.0, spool_radius_mm=9.0, proximal_joint_limit_deg=120.0),
])
def test_carriage_slides_its_full_travel_and_spool_turns_without_touching_knuckle_or_palm(design):
    from cad.primitive import apply

    parts = build_parts(design, "draft")
    travel = geo.drive(design).travel_mm
    for u, s in ((0.0, 0.0), (0.5 * travel, 1.0), (travel, 2.5)):
        poses = assemble(design, np.zeros((2, 2)), carriage_mm=[u, u], spool_rad=[s, s])
        posed = {n: apply(parts[INSTANCES[n]].manifold, poses[n]) for n in poses}
        for i in (0, 1):
            for moving in (f"finger_{i}_carriage", f"finger_{i}_spool"):
                for fixed in ("palm", f"finger_{i}_knuckle"):
                    assert (posed[moving] ^ posed[fixed]).volume() < 1e-6, (moving, fixed, u)
    # the check is not vacuous: a carriage pulled past its travel runs into the channel floor
    poses = assemble(design, np.zeros((2, 2)), carriage_mm=[travel + 5.0, 0.0])
    carriage = apply(parts["carriage"].manifold, poses["finger_0_carriage"])
    assert (carriage ^ apply(parts["palm"].manifold, poses["palm"])).volume() > 1.0
