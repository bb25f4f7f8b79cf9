"""The stand-in arm's visual meshes, read from pybullet_data's xArm6 URDF."""

from __future__ import annotations

import numpy as np
import pytest

from studio.sim.arm import arm_visual_meshes


def test_every_arm_link_with_a_visual_has_a_mesh_in_metres_in_its_link_frame():
    meshes = arm_visual_meshes()
    assert sorted(meshes) == ["arm_link1", "arm_link2", "arm_link3", "arm_link4", "arm_link5", "arm_link6",
                              "arm_link_base"]
    for name, mesh in meshes.items():
        assert len(mesh.faces) > 1000, name
        assert 0.05 < float(np.max(mesh.extents)) < 0.5, name  # metres, an xArm6's links
    # the base stands on its frame's z = 0 and is 0.155 m tall; link 2 is the long upper arm
    assert meshes["arm_link_base"].bounds[:, 2] == pytest.approx([0.0, 0.1548], abs=1e-3)
    assert meshes["arm_link2"].extents[1] == pytest.approx(0.3747, abs=1e-3)


def test_each_call_returns_copies_the_caller_may_change():
    first = arm_visual_meshes()["arm_link1"]
    first.apply_translation([1.0, 0.0, 0.0])
    assert arm_visual_meshes()["arm_link1"].bounds[0, 0] == pytest.approx(-0.048487, abs=1e-5)
