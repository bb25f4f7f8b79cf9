"""The one outcome taxonomy: every class from engine-neutral numbers, and its sign conventions."""

from __future__ import annotations

import pytest

from studio.sim.outcome import (
    EJECT_DISPLACEMENT_MM,
    OUTCOME_CLASSES,
    PULL_IN_DISPLACEMENT_MM,
    Evidence,
    classify,
)


def _ev(**kw) -> Evidence:
    base = dict(touched=True, squeeze_n=(3.0, 3.0), approach_displacement_mm=0.0, displacement_mm=0.0)
    base.update(kw)
    return Evidence(**base)


def test_a_cage_carried_through_the_lift_is_not_reported_as_held():
    v = classify(_ev(squeeze_n=(0.0, 2.5), lifted_mm=100.0, lift_height_mm=100.0, slip_mm=3.0))
    assert v.outcome == "caged", v.reason
    assert "finger_0 not pressing" in v.reason


def test_both_fingers_pressing_through_the_lift_is_held_and_carries_its_numbers():
    v = classify(_ev(squeeze_n=(2.0, 2.5), lifted_mm=99.0, lift_height_mm=100.0, slip_mm=0.4))
    assert v.outcome == "held"
    assert v.numbers["squeeze_n_finger_0"] == 2.0 and v.numbers["slip_mm"] == 0.4
    assert v.numbers["lifted_mm"] == 99.0 and v.numbers["contact_lost_s"] is None


def test_a_push_toward_the_palm_is_not_ejected():
    toward = -(EJECT_DISPLACEMENT_MM + 4.0)
    lost = classify(_ev(squeeze_n=(0.0, 0.0), approach_displacement_mm=toward, displacement_mm=-toward + 1.0,
                        contact_lost_s=0.4))
    assert lost.outcome != "ejected", lost.reason
    kept = classify(_ev(squeeze_n=(0.0, 1.0), approach_displacement_mm=toward, displacement_mm=-toward))
    assert kept.outcome == "pulled_in", kept.reason


def test_the_same_push_away_from_the_palm_with_contact_lost_is_ejected():
    away = EJECT_DISPLACEMENT_MM + 4.0
    v = classify(_ev(squeeze_n=(0.0, 0.0), approach_displacement_mm=away, displacement_mm=away, contact_lost_s=0.4))
    assert v.outcome == "ejected" and "0.40 s" in v.reason


def test_a_sideways_squeeze_out_with_contact_lost_is_ejected_but_a_short_one_is_caged():
    far = classify(_ev(squeeze_n=(0.0, 0.0), approach_displacement_mm=1.0, displacement_mm=30.0, contact_lost_s=0.2))
    near = classify(_ev(squeeze_n=(0.0, 0.0), approach_displacement_mm=1.0, displacement_mm=3.0, contact_lost_s=0.2))
    assert far.outcome == "ejected" and near.outcome == "caged"


def test_pulled_in_needs_more_than_the_stated_distance_toward_the_palm():
    small = classify(_ev(approach_displacement_mm=-(PULL_IN_DISPLACEMENT_MM - 1.0), displacement_mm=4.0))
    big = classify(_ev(approach_displacement_mm=-(PULL_IN_DISPLACEMENT_MM + 1.0), displacement_mm=6.0))
    assert small.outcome == "held" and big.outcome == "pulled_in"


def test_missed_dropped_and_diverged():
    assert classify(_ev(touched=False, squeeze_n=(0.0, 0.0))).outcome == "missed"
    dropped = classify(_ev(squeeze_n=(0.0, 0.0), lifted_mm=5.0, lift_height_mm=100.0, contact_lost_s=1.1))
    assert dropped.outcome == "dropped" and "5 of 100 mm" in dropped.reason
    assert classify(_ev(diverged="joint 3 past its stop")).outcome == "diverged"


@pytest.mark.parametrize("outcome", OUTCOME_CLASSES)
def test_every_class_is_reachable(outcome):
    cases = {
        "diverged": _ev(diverged="x"), "missed": _ev(touched=False),
        "ejected": _ev(squeeze_n=(0.0, 0.0), displacement_mm=50.0, contact_lost_s=0.1),
        "dropped": _ev(lifted_mm=0.0, lift_height_mm=100.0),
        "pulled_in": _ev(approach_displacement_mm=-20.0, displacement_mm=20.0),
        "held": _ev(), "caged": _ev(squeeze_n=(1.0, 0.0)),
    }
    assert classify(cases[outcome]).outcome == outcome
