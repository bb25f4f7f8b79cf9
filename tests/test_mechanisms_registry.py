"""The registry of tendon networks: one class per network, names checked once at each boundary."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from studio.design import MECHANISMS, GripperDesign
from studio.errors import DesignError
from studio.grasp.closing import close_outlines
from studio.grasp.planner import plan_grasps
from studio.grasp.pool import build_pool
from studio.mechanism import FingerMechanism
from studio.mechanisms import Coupled, MovablePulley, Sequential, SpringTendon, network_class
from studio.planar import circle_outline, close_against_outline, ejection_verdict, resample_outline

MISSPELT = "movable-pulley"


def test_the_registry_holds_the_four_networks_in_the_papers_order():
    assert MECHANISMS == ("movable_pulley", "sequential", "coupled", "spring_tendon")
    assert [network_class(n) for n in MECHANISMS] == [MovablePulley, Sequential, Coupled, SpringTendon]


@pytest.mark.parametrize("name", MECHANISMS)
def test_from_design_builds_the_named_networks_class(name):
    m = FingerMechanism.from_design(GripperDesign(), name)
    assert type(m) is network_class(name) and m.name == name
    assert FingerMechanism.from_design(GripperDesign(mechanism=name)) == m


@pytest.mark.parametrize("name", MECHANISMS)
def test_every_network_answers_the_same_interface(name):
    m = FingerMechanism.from_design(GripperDesign(), name)
    q = np.array([0.3, 0.2])
    assert m.joint_torques_nmm(2.0).shape == (2,)
    assert m.tendon_travel_mm(q) > 0
    f, tau = m.branch_tensions(m.tendon_travel_mm(q) + 1.0, q)
    assert f > 0 and tau.shape == (2,) and (tau >= 0).all() and tau.sum() > 0
    held = m.close(m.full_closing_travel_mm(), (True, False), (0.2, 0.0))
    assert held.q_rad[0] == pytest.approx(0.2)


def _check_names_the_choices(excinfo: pytest.ExceptionInfo[DesignError]) -> None:
    message = str(excinfo.value)
    assert MISSPELT in message and all(n in message for n in MECHANISMS)
    assert excinfo.value.field == "mechanism"


def test_an_unknown_name_is_refused_by_from_design_with_the_list_of_names():
    with pytest.raises(DesignError) as excinfo:
        FingerMechanism.from_design(GripperDesign(), MISSPELT)
    _check_names_the_choices(excinfo)


def test_an_unknown_name_is_refused_by_the_closing_functions():
    poly = circle_outline(20.0, (0.0, 40.0))
    pts, nrm = resample_outline(poly)
    with pytest.raises(DesignError) as excinfo:
        close_outlines(GripperDesign(), pts, nrm, np.zeros(len(pts), dtype=np.int64), 1, mechanism=MISSPELT)
    _check_names_the_choices(excinfo)
    with pytest.raises(DesignError) as excinfo:
        close_against_outline(GripperDesign(), poly, mechanism=MISSPELT)
    _check_names_the_choices(excinfo)
    with pytest.raises(DesignError) as excinfo:
        ejection_verdict(GripperDesign(), MISSPELT)
    _check_names_the_choices(excinfo)


def test_an_unknown_name_is_refused_by_the_planner_and_the_pool_before_any_work():
    # a sphere too big for the gripper: without the check the planner would return no grasps quietly
    too_big = trimesh.creation.icosphere(radius=400.0)
    with pytest.raises(DesignError) as excinfo:
        plan_grasps(GripperDesign(), too_big, num_grasps=1, mechanism=MISSPELT)
    _check_names_the_choices(excinfo)
    with pytest.raises(DesignError) as excinfo:
        build_pool(GripperDesign(), [too_big], per_object=1, mechanism=MISSPELT)
    _check_names_the_choices(excinfo)


def test_a_network_added_as_one_class_is_found_by_name_and_closes_in_the_one_solver():
    from studio.mechanisms import base
    from studio.mechanisms.differential import DifferentialNetwork

    class ThirdsLine(DifferentialNetwork):  # a made-up network: the line takes up a third of each arc
        name = "thirds_line_for_test"
        share = 1.0 / 3.0

    try:
        m = FingerMechanism.from_design(GripperDesign(), "thirds_line_for_test")
        assert isinstance(m, ThirdsLine)
        o1, o2 = m.q_open_rad  # the travel is taken up from the open stops
        expected = (m.r1_mm * (0.3 - o1) + m.r2_mm * (0.3 - o2)) / 3
        assert m.tendon_travel_mm(np.array([0.3, 0.3])) == pytest.approx(expected)
        closing = close_against_outline(GripperDesign(), circle_outline(32.5, (0.0, 34.5)),
                                        mechanism="thirds_line_for_test")
        assert closing.contact_links() == {(0, "proximal"), (0, "distal"), (1, "proximal"), (1, "distal")}
    finally:
        del base._REGISTRY["thirds_line_for_test"]
    with pytest.raises(DesignError):
        network_class("thirds_line_for_test")
