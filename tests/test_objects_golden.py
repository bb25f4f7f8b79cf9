"""Golden numbers of every library object (mesh size, volume, mass properties, pieces) in tests/golden/objects.json.

The planner's and simulator's results depend on these shapes: a change here must be deliberate.
Regenerate with `GRIPPER_STUDIO_UPDATE_GOLDEN=1 pytest tests/test_objects_golden.py` and review the diff.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from objects.library import get_object, object_names

GOLDEN = Path(__file__).parent / "golden" / "objects.json"
UPDATE = os.environ.get("GRIPPER_STUDIO_UPDATE_GOLDEN") == "1"


def _numbers(name: str) -> dict:
    obj = get_object(name)
    moments, _ = obj.principal_inertia()
    return {
        "num_triangles": int(len(obj.mesh.faces)),
        "num_vertices": int(len(obj.mesh.vertices)),
        "euler_number": int(obj.mesh.euler_number),
        "num_pieces": len(obj.collision_pieces()),
        "size_mm": [round(v, 6) for v in obj.size_mm],
        "volume_mm3": round(obj.volume_mm3, 3),
        "material_volume_mm3": round(obj.material_volume_mm3, 3),
        "mass_g": obj.mass_g,
        "center_of_mass_mm": [round(float(v), 6) + 0.0 for v in obj.center_of_mass_mm],
        "principal_inertia_kg_m2": [float(f"{v:.9g}") for v in moments],
    }


def test_golden_file_covers_exactly_the_library():
    if UPDATE:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(json.dumps({n: _numbers(n) for n in object_names()}, indent=1) + "\n")
    assert sorted(json.loads(GOLDEN.read_text())) == sorted(object_names())


@pytest.mark.parametrize("name", object_names())
def test_object_numbers_match_the_golden_file(name):
    golden = json.loads(GOLDEN.read_text())[name]
    now = _numbers(name)
    for key in ("num_triangles", "num_vertices", "euler_number", "num_pieces", "mass_g"):
        assert now[key] == golden[key], key
    for key in ("size_mm", "volume_mm3", "material_volume_mm3", "principal_inertia_kg_m2"):
        assert np.allclose(now[key], golden[key], rtol=1e-6, atol=0), key
    assert np.allclose(now["center_of_mass_mm"], golden["center_of_mass_mm"], rtol=1e-6, atol=1e-6)
