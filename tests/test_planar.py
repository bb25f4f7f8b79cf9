"""Closing-plane kinematics and the quasi-static closing against an outline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from studio.design import GripperDesign
from studio.planar import (
    FingerGeometry,
    circle_outline,
    close_against_outline,
    ejection_verdict,
    fingers_interfere,
)


def test_open_fingers_stand_at_half_the_palm_width_and_point_up():
    d = GripperDesign()
    for finger, side in ((0, -1), (1, 1)):
        j1, j2, tip = FingerGeometry.from_design(d, finger).joints(np.zeros(2))
        assert j1 == pytest.approx([side * 45.0, 34.2])
        assert j2 == pytest.approx([side * 45.0, 34.2 + 58.4])
        assert tip == pytest.approx([side * 45.0, 34.2 + 58.4 + 44.4])


def test_flexion_turns_both_fingers_towards_the_centre():
    d = GripperDesign()
    q = np.array([math.pi / 2, 0.0])
    _, j2_left, _ = FingerGeometry.from_design(d, 0).joints(q)
    _, j2_right, _ = FingerGeometry.from_design(d, 1).joints(q)
    assert j2_left == pytest.approx([-45.0 + 58.4, 34.2])
    assert j2_right == pytest.approx([45.0 - 58.4, 34.2])


def test_free_closing_follows_the_mechanism_to_the_stops():
    d = GripperDesign()
    c = close_against_outline(d, None)
    assert not c.contacts
    assert c.final_q_rad[0] == pytest.approx(d.joint_limits_rad, abs=1e-6)
    assert np.all(np.diff(c.q_rad[:, 0, 0]) >= -1e-12)


def test_closing_on_a_centred_cylinder_is_symmetric_and_touches_all_four_links():
    d = GripperDesign()
    c = close_against_outline(d, circle_outline(32.5, (0.0, 34.5)))
    assert c.contact_links() == {(0, "proximal"), (0, "distal"), (1, "proximal"), (1, "distal")}
    q = c.final_q_rad
    assert q[0] == pytest.approx(q[1], abs=0.02)
    for contact in c.contacts:
        # contacts lie on the circle and their normals point into it
        assert np.linalg.norm(contact.point_mm - [0.0, 34.5]) == pytest.approx(32.5, abs=1.0)
        assert np.dot(contact.normal, np.array([0.0, 34.5]) - contact.point_mm) > 0


def test_coupled_fingers_stop_at_the_first_contact():
    c = close_against_outline(GripperDesign(mechanism="coupled"), circle_outline(32.5, (0.0, 34.5)))
    assert {link for _, link in c.contact_links()} == {"proximal"}


def test_an_object_wider_than_the_open_fingers_is_flagged():
    c = close_against_outline(GripperDesign(), circle_outline(50.0, (0.0, 52.0)))
    assert c.initial_overlap


def test_long_fingers_on_a_narrow_palm_interfere_when_closed():
    d = GripperDesign(palm_width_mm=60.0, proximal_length_mm=75.0, distal_length_mm=45.0)
    assert fingers_interfere(d, np.full((2, 2), math.radians(90)))
    assert not fingers_interfere(d, np.zeros((2, 2)))


def test_default_design_holds_the_reference_bottle_stably_but_coupled_is_unbalanced():
    assert ejection_verdict(GripperDesign()).verdict == "stable"
    assert ejection_verdict(GripperDesign(), "coupled").verdict == "unbalanced (proximal only)"
