"""GripperDesign: defaults, bounds from metadata, cross-field rules, files."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from studio.design import (
    FIELD_SPECS,
    GROUPS,
    MECHANISMS,
    GripperDesign,
    apply_overrides,
    design_from_mapping,
    design_to_text,
    load_design,
    optimisable_fields,
    save_design,
)
from studio.errors import DesignError


def _strategy(spec):
    if spec.kind == "choice":
        return st.sampled_from(spec.choices)
    if spec.kind == "int":
        return st.integers(int(spec.lo), int(spec.hi))
    return st.floats(spec.lo, spec.hi, allow_nan=False, allow_infinity=False)


designs_in_bounds = st.fixed_dictionaries({name: _strategy(s) for name, s in FIELD_SPECS.items()})


def test_defaults_are_the_papers_optimum_and_pulley_ratio():
    d = GripperDesign()
    assert (d.knuckle_length_mm, d.proximal_length_mm, d.distal_length_mm) == (34.2, 58.4, 44.4)
    assert d.pulley_ratio == pytest.approx(1.35, abs=1e-9)
    assert d.mechanism == "movable_pulley"
    assert d.motor_gear_ratio == 100 and d.motor_stall_torque_nm == 0.0125
    assert d.motor_rated_torque_nm == 0.00569 and d.motor_no_load_speed_rpm == 1200 and d.motor_mass_g == 50


def test_link_bounds_are_the_papers_table_1_and_are_the_optimiser_coordinates():
    bounds = {s.name: (s.lo, s.hi) for s in optimisable_fields()}
    assert bounds == {
        "knuckle_length_mm": (25.0, 35.0),
        "proximal_length_mm": (45.0, 75.0),
        "distal_length_mm": (25.0, 45.0),
    }


def test_every_field_has_unit_or_kind_in_name_label_group_and_bounds():
    units = ("_mm", "_deg", "_nm", "_rpm", "_g", "_a", "_n", "_per_rad", "_hz", "_bits", "_ratio",
             "_per_mm", "_g_per_cm3", "_n_per_mm")
    for name, spec in FIELD_SPECS.items():
        assert spec.group in GROUPS, name
        assert spec.label and spec.help, name
        if spec.kind == "choice":
            assert spec.default in spec.choices
            continue
        assert name.endswith(units) or name == "motor_gear_ratio", f"{name} carries no unit"
        assert spec.lo < spec.hi and spec.step > 0
        assert spec.lo <= spec.default <= spec.hi


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(values=designs_in_bounds)
def test_every_in_bounds_design_validates_and_round_trips_or_is_refused_naming_a_field(values, tmp_path_factory):
    try:
        d = GripperDesign(**values)
    except DesignError as exc:
        assert exc.field in FIELD_SPECS
        assert exc.field in str(exc) and "allowed" in str(exc)
        return
    tmp = tmp_path_factory.mktemp("rt")
    for suffix in (".toml", ".json"):
        path = save_design(d, tmp / f"d{suffix}")
        assert load_design(path) == d


@pytest.mark.parametrize("name", [n for n, s in FIELD_SPECS.items() if s.kind != "choice"])
def test_out_of_bounds_values_are_refused_naming_the_field_value_and_range(name):
    spec = FIELD_SPECS[name]
    for bad in (spec.lo - max(spec.step, 1e-3), spec.hi + max(spec.step, 1e-3)):
        with pytest.raises(DesignError) as info:
            GripperDesign().replace(**{name: bad})
        msg = str(info.value)
        assert name in msg and "allowed" in msg and f"{spec.lo:g}" in msg and f"{spec.hi:g}" in msg
        assert info.value.field == name


def test_non_numbers_and_nan_are_refused():
    with pytest.raises(DesignError, match="proximal_length_mm"):
        GripperDesign().replace(proximal_length_mm="long")
    with pytest.raises(DesignError, match="proximal_length_mm"):
        GripperDesign().replace(proximal_length_mm=math.nan)
    with pytest.raises(DesignError, match="sensor_resolution_bits"):
        GripperDesign().replace(sensor_resolution_bits=12.5)


def test_unknown_mechanism_lists_the_choices():
    with pytest.raises(DesignError) as info:
        GripperDesign().replace(mechanism="gears")
    for m in MECHANISMS:
        assert m in str(info.value)


def test_unknown_field_gets_did_you_mean_and_the_field_list():
    with pytest.raises(DesignError) as info:
        GripperDesign().replace(proximal_lenght_mm=60)
    msg = str(info.value)
    assert "Did you mean proximal_length_mm" in msg and "knuckle_length_mm" in msg


def test_pulley_that_leaves_no_wall_around_the_pin_bore_is_refused():
    with pytest.raises(DesignError) as info:
        GripperDesign().replace(distal_pulley_radius_mm=3.0, pin_diameter_mm=4.0)
    assert info.value.field == "distal_pulley_radius_mm" and "min_wall_mm" in str(info.value)


def test_pulley_larger_than_the_link_thickness_is_refused():
    with pytest.raises(DesignError) as info:
        GripperDesign().replace(proximal_pulley_radius_mm=11.0)
    assert info.value.field == "proximal_pulley_radius_mm" and "link_thickness_mm" in str(info.value)


def test_fingers_too_close_for_their_thickness_are_refused():
    with pytest.raises(DesignError) as info:
        GripperDesign().replace(palm_width_mm=50.0, link_thickness_mm=28.0)
    assert info.value.field == "palm_width_mm"


def test_replace_keeps_the_original_when_the_change_is_bad():
    d = GripperDesign()
    with pytest.raises(DesignError):
        d.replace(proximal_length_mm=100)
    assert d.proximal_length_mm == 58.4


def test_files_refuse_unknown_keys_and_wrong_versions_and_fill_missing_keys(tmp_path):
    p = tmp_path / "d.toml"
    p.write_text('schema_version = 1\nproximal_length_mm = 60.0\n')
    assert load_design(p) == GripperDesign(proximal_length_mm=60.0)
    p.write_text('schema_version = 1\nproximal_length = 60.0\n')
    with pytest.raises(DesignError, match="proximal_length.*Did you mean"):
        load_design(p)
    p.write_text('schema_version = 7\n')
    with pytest.raises(DesignError, match="schema_version"):
        load_design(p)
    p.write_text("this is = = not toml")
    with pytest.raises(DesignError, match="not valid TOML"):
        load_design(p)
    with pytest.raises(DesignError, match="cannot read"):
        load_design(tmp_path / "missing.toml")


def test_json_text_round_trips_with_schema_version():
    d = GripperDesign(mechanism="coupled", proximal_length_mm=50.0)
    data = json.loads(design_to_text(d, "json"))
    assert data["schema_version"] == 1
    assert design_from_mapping(data) == d


def test_overrides_parse_numbers_and_choices_and_refuse_bad_syntax():
    d = apply_overrides(GripperDesign(), ["proximal_length_mm=60", "mechanism=sequential"])
    assert d.proximal_length_mm == 60.0 and d.mechanism == "sequential"
    with pytest.raises(DesignError, match="field=value"):
        apply_overrides(GripperDesign(), ["proximal_length_mm"])
    with pytest.raises(DesignError, match="not a number"):
        apply_overrides(GripperDesign(), ["proximal_length_mm=abc"])


def test_save_is_atomic_and_leaves_no_temporary_files(tmp_path):
    save_design(GripperDesign(), tmp_path / "a.toml")
    assert [p.name for p in tmp_path.iterdir()] == ["a.toml"]
    with pytest.raises(DesignError):
        save_design(GripperDesign(), tmp_path / "a.yaml")
    assert [p.name for p in tmp_path.iterdir()] == ["a.toml"]


@pytest.mark.parametrize("name", list(FIELD_SPECS))
def test_each_field_at_its_bounds_round_trips_or_is_refused_naming_a_field(name, tmp_path):
    spec = FIELD_SPECS[name]
    values = spec.choices if spec.kind == "choice" else (spec.lo, spec.hi)
    for value in values:
        try:
            d = GripperDesign().replace(**{name: value})
        except DesignError as exc:
            assert exc.field in FIELD_SPECS and "allowed" in str(exc)
            continue
        assert load_design(save_design(d, tmp_path / "x.json")) == d
        assert load_design(save_design(d, tmp_path / "x.toml")) == d
