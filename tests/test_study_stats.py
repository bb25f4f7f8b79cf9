"""Wilson intervals and rates of the Fig. 13 study; the equal-torque scaling from the registry."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from studio.design import GripperDesign
from studio.mechanism import FingerMechanism, MotorModel
from studio.study import StudyConfig, StudyError, equal_torque_factor, network_design, wilson_interval
from studio.study.config import study_object, thin_cylinder
from studio.study.stats import intervals_separate, median


@pytest.mark.parametrize(("k", "n", "lo", "hi"), [(0, 10, 0.0, 0.2775), (5, 10, 0.2366, 0.7634),
                                                  (10, 10, 0.7225, 1.0), (1, 20, 0.0089, 0.2361)])
def test_wilson_known_values(k, n, lo, hi):
    a, b = wilson_interval(k, n)
    assert a == pytest.approx(lo, abs=1e-4) and b == pytest.approx(hi, abs=1e-4)


def test_wilson_edges():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson_interval(3, 2)
    assert intervals_separate((0.0, 0.2), (0.3, 0.9)) and not intervals_separate((0.0, 0.4), (0.3, 0.9))
    assert median([3.0, None, 1.0, float("nan"), 2.0]) == 2.0 and math.isnan(median([]))


def test_equal_torque_sequential_matches_the_movable_pulley_at_the_design_force():
    design = GripperDesign()
    scaled, mech = network_design(design, "sequential_equal_torque")
    assert mech == "sequential" and equal_torque_factor(design) != 1.0
    mp = FingerMechanism.from_design(design, "movable_pulley").joint_torques_nmm(
        MotorModel.from_design(design).max_force_n)
    seq = FingerMechanism.from_design(scaled, "sequential").joint_torques_nmm(
        MotorModel.from_design(scaled).max_force_n)
    np.testing.assert_allclose(seq, mp, rtol=1e-9)
    # same force: sequential's torques are not the movable pulley's
    same, _ = network_design(design, "sequential")
    assert not np.allclose(FingerMechanism.from_design(same, "sequential").joint_torques_nmm(
        MotorModel.from_design(same).max_force_n), mp)
    # the factor follows the pulleys of the design, it is not a constant
    other = dataclasses.replace(design, distal_pulley_radius_mm=design.distal_pulley_radius_mm * 1.1)
    assert equal_torque_factor(other) == pytest.approx(equal_torque_factor(design))


def test_config_json_round_trip_and_sizes():
    full = StudyConfig.full()
    assert StudyConfig.from_dict(json.loads(full.to_json())) == full
    assert full.num_tasks() == 8000  # 5 networks x 8 objects x 2 masses x 20 gaps x 5 seeds
    gaps = full.gaps_mm()
    d = full.base_design()
    assert len(gaps) == 20 and gaps[0] == 5.0 and gaps[-1] == pytest.approx(d.knuckle_length_mm + d.proximal_length_mm)
    with pytest.raises(StudyError, match="gaps=0"):
        StudyConfig(gaps=0)
    with pytest.raises(StudyError, match="networks"):
        StudyConfig(networks=("knot",))


def test_mass_scaled_object_scales_its_inertia():
    light, heavy = study_object("cylinder_60mm", 3.0), study_object("cylinder_60mm", 300.0)
    assert light.mass_g == 3.0 and heavy.mass_g == 300.0
    np.testing.assert_allclose(heavy.inertia_kg_m2, 100.0 * light.inertia_kg_m2)
    c = thin_cylinder(60.0)
    assert c.size_mm[0] == pytest.approx(60.0, abs=0.5) and c.size_mm[2] == pytest.approx(120.0)
