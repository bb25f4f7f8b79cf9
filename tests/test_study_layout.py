"""The palm gap of the side approach (studio.sim.layout, no physics): it moves the palm, the default is
unchanged, and a start overlapping the open gripper is told."""

from __future__ import annotations

import numpy as np
import pytest

from objects.library import get_object
from studio.design import GripperDesign
from studio.errors import SimulationError
from studio.sim.layout import PALM_CLEARANCE_M, start_layout, start_overlaps
from studio.sim.mujoco_scene import MjScene
from studio.sim.scene import Scene
from studio.study.config import thin_cylinder


def test_palm_gap_moves_the_palm_and_only_the_palm():
    design, obj = GripperDesign(), get_object("pet_bottle_500ml_empty")
    base = start_layout(design, obj, approach="side")
    near = start_layout(design, obj, approach="side", palm_gap_m=PALM_CLEARANCE_M)
    far = start_layout(design, obj, approach="side", palm_gap_m=0.05)
    np.testing.assert_array_equal(base.palm_position_m, near.palm_position_m)  # the bottle fits: preset = 5 mm
    assert near.palm_position_m[0] - far.palm_position_m[0] == pytest.approx(0.05 - PALM_CLEARANCE_M)
    np.testing.assert_array_equal(near.palm_position_m[1:], far.palm_position_m[1:])
    np.testing.assert_array_equal(near.object_position_m, far.object_position_m)
    # with jitter: the same seed draws the same object pose whatever the gap
    a = start_layout(design, obj, approach="side", rng=np.random.default_rng(3), palm_gap_m=0.02)
    b = start_layout(design, obj, approach="side", rng=np.random.default_rng(3), palm_gap_m=0.06)
    np.testing.assert_array_equal(a.object_position_m, b.object_position_m)


def test_palm_gap_needs_the_side_approach_and_a_distance():
    design, obj = GripperDesign(), get_object("plastic_cup")
    with pytest.raises(SimulationError, match="palm_gap_m"):
        start_layout(design, obj, approach="top", palm_gap_m=0.01)
    with pytest.raises(SimulationError, match="palm_gap_m"):
        start_layout(design, obj, approach="side", palm_gap_m=-0.01)


def test_overlap_at_the_start_is_told():
    design = GripperDesign()
    wide = thin_cylinder(90.0)  # wider than the gap between the knuckles: it overlaps them at the palm
    assert start_overlaps(design, start_layout(design, wide, approach="side", palm_gap_m=0.005)) is not None
    narrow = thin_cylinder(40.0)
    assert start_overlaps(design, start_layout(design, narrow, approach="side", palm_gap_m=0.005)) is None
    touching = start_layout(design, narrow, approach="side", palm_gap_m=0.0)
    assert start_overlaps(design, touching) is None


@pytest.mark.parametrize("engine", ["mujoco", "pybullet"])
def test_palm_gap_reaches_both_engines_scenes(engine):
    design, obj = GripperDesign(), thin_cylinder(50.0)
    xs = []
    for gap in (0.01, 0.04):
        if engine == "mujoco":
            xs.append(float(MjScene(design, obj, approach="side", palm_gap_m=gap).mount_pos[0]))
        else:
            scene = Scene(design, obj, approach="side", palm_gap_m=gap)
            xs.append(float(scene.mount_pos[0]))
            scene.close_world()
    assert xs[0] - xs[1] == pytest.approx(0.03, abs=1e-9)
