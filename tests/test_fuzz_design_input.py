"""Hypothesis fuzzing of what a user types or uploads: design files (JSON, TOML, raw bytes) and --set
values. Every example ends in a valid design or a DesignError with a short message, never another
exception (about 4,000 examples in all)."""

from __future__ import annotations

import json
import math

import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from studio.cli import main
from studio.design import FIELD_SPECS, GripperDesign, apply_overrides, design_from_text
from studio.errors import DesignError

FIELDS = sorted(FIELD_SPECS)
FUZZ = settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Numbers that break naive code: non-finite, overflowing, huge integers, edges of every field.
NASTY_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([0, -1, 2**63, 2**64, 10**400, -(10**400), 1e308, 5e-324, -0.0]),
    st.sampled_from([v for s in FIELD_SPECS.values() if s.kind != "choice" for v in (s.lo, s.hi)]),
)
SCALARS = st.one_of(st.none(), st.booleans(), NASTY_NUMBERS, st.text(max_size=30),
                    st.sampled_from([c for s in FIELD_SPECS.values() for c in s.choices]))
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=3)
                      | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=6)
KEYS = st.one_of(st.sampled_from(FIELDS), st.just("schema_version"), st.text(max_size=20))
MAPPINGS = st.dictionaries(KEYS, VALUES, max_size=6)

SET_TEXT = st.one_of(
    st.text(max_size=40),
    st.sampled_from(["inf", "-inf", "nan", "1e400", "-1e400", "9" * 400, "1_000", "0x10", " 12 ", "1e-400"]),
    NASTY_NUMBERS.map(repr),
)


def _outcome(make) -> None:
    try:
        design = make()
    except DesignError as exc:
        assert len(str(exc)) < 3000, f"an error of {len(str(exc))} characters"
        return
    assert isinstance(design, GripperDesign)
    for spec in FIELD_SPECS.values():  # what validates is in bounds and of the field's type
        value = getattr(design, spec.name)
        if spec.kind == "choice":
            assert value in spec.choices
        else:
            assert isinstance(value, int if spec.kind == "int" else float) and math.isfinite(value)
            assert spec.lo <= value <= spec.hi


@FUZZ
@given(MAPPINGS)
def test_any_json_design_file_is_a_design_or_a_design_error(data):
    text = json.dumps(data, allow_nan=True)
    _outcome(lambda: design_from_text(text, "json"))


def _toml_safe(value):
    if value is None:
        return "none"
    if isinstance(value, list):
        return [_toml_safe(v) for v in value]
    if isinstance(value, dict):
        return {k: _toml_safe(v) for k, v in value.items()}
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 2**63:
        return str(value)
    return value


@FUZZ
@given(MAPPINGS)
def test_any_toml_design_file_is_a_design_or_a_design_error(data):
    text = tomli_w.dumps(_toml_safe(data))
    _outcome(lambda: design_from_text(text, "toml"))


@settings(max_examples=800, deadline=None)
@given(st.binary(max_size=200), st.sampled_from(["json", "toml"]))
def test_any_bytes_as_a_design_file_are_a_design_or_a_design_error(raw, fmt):
    _outcome(lambda: design_from_text(raw, fmt))


@FUZZ
@given(st.lists(st.tuples(st.one_of(st.sampled_from(FIELDS), st.text(max_size=12)), SET_TEXT), max_size=4))
def test_any_set_values_are_a_design_or_a_design_error(pairs):
    _outcome(lambda: apply_overrides(GripperDesign(), [f"{name}={text}" for name, text in pairs]))


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(FIELDS), SET_TEXT)
def test_the_cli_answers_any_set_value_with_exit_0_or_one_error_line(name, text):
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["design", "show", "--json", "--set", f"{name}={text}"])
    assert code in (0, 2)
    if code == 2:
        assert err.getvalue().startswith("error: ") and err.getvalue().count("\n") == 1
