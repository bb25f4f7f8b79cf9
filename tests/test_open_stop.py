"""Open stops past parallel: one design field per joint, rebuilt in the CAD, the URDF, the planner and the simulator."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from cad.part import build_part
from cad.urdf import urdf_package_files
from objects.library import get_object
from studio.design import GripperDesign
from studio.errors import DesignError
from studio.grasp.planner import aperture_mm, plan_grasps
from studio.mechanism import FingerMechanism

PARALLEL = GripperDesign(proximal_open_stop_deg=0.0, distal_open_stop_deg=0.0)
SPLAYED = GripperDesign(proximal_open_stop_deg=-20.0, distal_open_stop_deg=-5.0)


def test_the_open_stop_turns_the_stop_lug_and_the_spring_leg_slot_in_the_cad():
    for name in ("knuckle", "proximal"):
        a, b = build_part(PARALLEL, name), build_part(SPLAYED, name)
        assert abs(a.volume_mm3 - b.volume_mm3) > 1.0, name
    # the knuckle's stop lug (above the proximal joint at z = K) turns dorsally (link -x) with the open stop
    def lug_x(design: GripperDesign) -> float:
        v = build_part(design, "knuckle").link_mesh().vertices
        return float(v[v[:, 2] > design.knuckle_length_mm + 1.0, 0].min())

    half = PARALLEL.link_thickness_mm / 2
    assert lug_x(PARALLEL) == pytest.approx(-half, abs=0.2)
    assert lug_x(SPLAYED) < -half - 2.0
    # the distal's own spring-leg slot follows its open stop
    assert build_part(PARALLEL, "distal").volume_mm3 != pytest.approx(build_part(SPLAYED, "distal").volume_mm3,
                                                                      abs=1e-3)


def test_the_open_stop_is_the_urdf_lower_limit():
    root = ET.fromstring(urdf_package_files(SPLAYED)["gripper.urdf"])
    lower = {j.get("name"): float(j.find("limit").get("lower")) for j in root.iter("joint")
             if j.get("type") == "revolute"}
    for i in (0, 1):
        assert lower[f"finger_{i}_proximal_joint"] == pytest.approx(math.radians(-20.0))
        assert lower[f"finger_{i}_distal_joint"] == pytest.approx(math.radians(-5.0))


def test_the_closing_law_starts_on_the_open_stop_and_keeps_its_shape():
    a, b = FingerMechanism.from_design(PARALLEL), FingerMechanism.from_design(SPLAYED)
    assert b.close(0.0).q_rad == pytest.approx(SPLAYED.open_stops_rad)
    for u in (1.0, 3.0, 6.0):  # the same flexion from the open stop for the same tendon travel
        dq = np.subtract(b.close(u).q_rad, SPLAYED.open_stops_rad)
        assert dq == pytest.approx(np.subtract(a.close(u).q_rad, 0.0), abs=1e-9) or u > a.full_closing_travel_mm()


def test_the_planner_splays_the_fingers_and_straddles_the_widest_can():
    assert aperture_mm(PARALLEL) == pytest.approx(PARALLEL.palm_width_mm - PARALLEL.link_thickness_mm)
    assert aperture_mm(SPLAYED) > 100.0
    can = get_object("master_chef_can")  # 102 mm across
    assert plan_grasps(PARALLEL, can, num_grasps=4, seed=0) == []
    grasps = plan_grasps(SPLAYED, can, num_grasps=4, seed=0)
    assert grasps
    for g in grasps:  # every closing starts from the splayed pose
        assert g.q_history_rad[0] == pytest.approx(np.broadcast_to(SPLAYED.open_stops_rad, (2, 2)))
    bottle = get_object("pet_bottle_500ml_empty")
    pa = plan_grasps(PARALLEL, bottle, num_grasps=3, seed=0)
    pb = plan_grasps(SPLAYED, bottle, num_grasps=3, seed=0)
    assert not np.allclose([g.object_T_gripper for g in pa], [g.object_T_gripper for g in pb])


def test_an_open_stop_the_spring_legs_cannot_follow_is_refused_naming_the_field():
    with pytest.raises(DesignError, match="proximal_open_stop_deg"):
        GripperDesign(proximal_open_stop_deg=-45.0, proximal_joint_limit_deg=120.0, proximal_spring_preload_deg=30.0)
    with pytest.raises(DesignError, match="allowed: -45 to 0"):
        GripperDesign(proximal_open_stop_deg=5.0)


def test_the_simulator_starts_the_fingers_on_their_open_stops():
    pytest.importorskip("pybullet")
    from studio.sim.trial import Scene

    scene = Scene(SPLAYED, None)
    try:
        scene.run(0.005)
        q = np.array(scene.q_full[:4]).reshape(2, 2)
    finally:
        scene.close_world()
    assert q == pytest.approx(np.broadcast_to(SPLAYED.open_stops_rad, (2, 2)), abs=1e-3)
