"""studio.api: a curated public API, every name of it documented in docs/api.md."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from studio import api
from studio.errors import DesignError

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def test_every_public_name_exists_and_is_documented():
    documented = set(re.findall(r"`([A-Za-z_][A-Za-z_0-9]*)`", DOC.read_text()))
    assert len(api.__all__) == len(set(api.__all__))
    for name in api.__all__:
        assert hasattr(api, name), name
        assert name in documented, f"{name} is not in docs/api.md"


def test_the_api_refuses_a_misspelt_mechanism_with_the_list_of_names():
    with pytest.raises(DesignError, match="movable_pulley, sequential, coupled, spring_tendon"):
        api.FingerMechanism.from_design(api.GripperDesign(), "movable-pulley")
