"""Trial start layout (no physics): object placement, gripper pose, thinned collision hulls."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from objects.library import get_object
from studio.design import GripperDesign
from studio.errors import SimulationError
from studio.sim.layout import (
    DOWN_WXYZ,
    MAX_HULL_VERTICES,
    SIDE_WXYZ,
    TABLE_CLEARANCE_M,
    open_finger_profile_mm,
    start_layout,
    thin_hull,
    top_palm_height_m,
)


def test_thinned_hull_keeps_at_most_the_vertex_budget_and_stays_within_a_millimetre_and_a_half():
    pieces = [np.asarray(p.vertices) for p in get_object("pet_bottle_500ml_empty").collision_pieces()]
    big = max(pieces, key=len)
    assert len(big) > MAX_HULL_VERTICES
    kept, deviation = thin_hull(big, MAX_HULL_VERTICES)
    assert len(kept) <= MAX_HULL_VERTICES
    assert 0.0 < deviation < 1.5  # mm: how far the original lies outside the thinned hull
    assert ConvexHull(kept).volume > 0.97 * ConvexHull(big).volume


def test_top_approach_lays_the_bottle_across_the_fingers_and_keeps_the_fingertips_off_the_table():
    design = GripperDesign()
    lay = start_layout(design, get_object("pet_bottle_500ml_empty"))
    assert lay.placed.pose == "on_side" and lay.palm_wxyz == DOWN_WXYZ
    b = lay.object_model.bounds_m()
    assert b[1][1] - b[0][1] > 0.15  # the long axis lies along y, the joint axes
    _, deepest_mm = open_finger_profile_mm(design)
    assert lay.palm_position_m[2] >= deepest_mm * 1e-3 + TABLE_CLEARANCE_M - 1e-9


def test_an_object_wider_than_the_open_fingers_starts_below_the_fingertips_not_between_them():
    design = GripperDesign(proximal_open_stop_deg=0.0)  # open to parallel: 72 mm between the fingers
    lay = start_layout(design, get_object("master_chef_can"))  # 102 mm
    top = lay.object_model.bounds_m()[1][2] - lay.object_model.bounds_m()[0][2]
    finger_m = (design.knuckle_length_mm + design.proximal_length_mm + design.distal_length_mm) * 1e-3
    assert lay.palm_position_m[2] > top + finger_m


def test_splayed_fingers_straddle_the_widest_can_with_the_palm_as_low_as_they_allow():
    design = GripperDesign()  # the default open stop splays the fingers
    lay = start_layout(design, get_object("master_chef_can"))
    top = lay.object_model.bounds_m()[1][2] - lay.object_model.bounds_m()[0][2]
    profile, deepest_mm = open_finger_profile_mm(design)
    palm = lay.palm_position_m[2]
    assert palm < top + deepest_mm * 1e-3  # the fingertips reach below the can's top: it is between them
    assert palm >= deepest_mm * 1e-3 + TABLE_CLEARANCE_M - 1e-9
    # one millimetre lower and the can would not pass between the splayed links (or the tips touch the table)
    width = lay.object_model.bounds_m()[1][0] - lay.object_model.bounds_m()[0][0]
    assert top_palm_height_m(design, width, top) == pytest.approx(palm)
    assert profile[-1, 1] > 0.5e3 * width  # the splayed fingertips are wider apart than the can


def test_side_approach_stands_the_object_and_puts_the_palm_next_to_it():
    lay = start_layout(GripperDesign(), get_object("pet_bottle_500ml_empty"), approach="side")
    assert lay.placed.pose == "upright" and lay.palm_wxyz == SIDE_WXYZ
    near_x = lay.object_position_m[0] - 0.5 * 0.065
    assert 0.0 < near_x - lay.palm_position_m[0] < 0.01


def test_unknown_approach_is_refused_with_the_choices():
    with pytest.raises(SimulationError, match="top, side"):
        start_layout(GripperDesign(), get_object("golf_ball"), approach="below")
