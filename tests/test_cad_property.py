"""Property tests over random in-bounds designs: every design builds valid parts or is refused clearly."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cad.check import check_part
from cad.part import build_parts
from studio.design import FIELD_SPECS, GripperDesign
from studio.errors import DesignError

#: The fields the CAD reads (besides these, a design's fields only feed the simulation).
GEOMETRY_FIELDS = (
    "knuckle_length_mm", "proximal_length_mm", "distal_length_mm", "link_width_mm", "link_thickness_mm",
    "palm_width_mm", "proximal_joint_limit_deg", "distal_joint_limit_deg", "proximal_pulley_radius_mm",
    "distal_pulley_radius_mm", "proximal_spring_nmm_per_rad", "distal_spring_nmm_per_rad",
    "proximal_spring_preload_deg", "distal_spring_preload_deg", "spool_radius_mm", "motor_shaft_diameter_mm",
    "tendon_diameter_mm", "coupled_pass_radius_mm", "magnet_diameter_mm", "magnet_thickness_mm",
    "pin_diameter_mm", "print_clearance_mm", "min_wall_mm",
)


def _value(name: str) -> st.SearchStrategy:
    spec = FIELD_SPECS[name]
    assert spec.lo is not None and spec.hi is not None
    return st.floats(spec.lo, spec.hi, allow_nan=False, allow_infinity=False)


@st.composite
def in_bounds_fields(draw) -> dict:
    return {name: draw(_value(name)) for name in GEOMETRY_FIELDS}


def _design_or_refusal(values: dict) -> GripperDesign | None:
    try:
        return GripperDesign(**values)
    except DesignError as exc:
        assert exc.field in FIELD_SPECS and str(exc)
        return None


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(in_bounds_fields())
def test_every_in_bounds_design_builds_watertight_parts_or_is_refused_by_validation(values):
    design = _design_or_refusal(values)
    if design is None:
        return
    for name, part in build_parts(design, "draft").items():
        c = check_part(part, design)
        assert c.status == "NoError", name
        assert c.watertight and c.stl_watertight, (name, values)
        assert c.volume_mm3 > 0 and c.mass_g > 0, name


@st.composite
def valid_designs(draw) -> GripperDesign:
    """Designs near the default that the validation accepts: one to three fields moved within bounds."""
    names = draw(st.lists(st.sampled_from(GEOMETRY_FIELDS), min_size=1, max_size=3, unique=True))
    changes = {n: draw(_value(n)) for n in names}
    design = _design_or_refusal({**GripperDesign().to_dict(), **changes})
    if design is None:
        return GripperDesign()
    return design


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(valid_designs())
def test_designs_the_validation_accepts_always_build_parts_that_reload_watertight(design):
    for name, part in build_parts(design, "draft").items():
        c = check_part(part, design)
        changed = {k: v for k, v in design.to_dict().items() if v != getattr(GripperDesign(), k)}
        assert c.status == "NoError" and c.watertight and c.stl_watertight, (name, changed)
