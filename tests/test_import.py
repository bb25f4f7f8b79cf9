"""User mesh import: good round trips in every format, the unit rule, mass, and a corpus of bad files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from objects import collision
from objects.importer import FORMATS, import_mesh, infer_units
from objects.library import get_object
from studio.cli import main
from studio.errors import ObjectError


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    """Each test decomposes into its own cache directory, never the user's."""
    monkeypatch.setenv("GRIPPER_STUDIO_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(collision, "_memory", {})


def _export(mesh: trimesh.Trimesh, fmt: str) -> bytes:
    data = mesh.export(file_type=fmt)
    return data.encode() if isinstance(data, str) else data


def _box(x=40.0, y=30.0, z=20.0) -> trimesh.Trimesh:
    return trimesh.creation.box((x, y, z))


def _u_block() -> trimesh.Trimesh:
    """A concave U-shaped block, 60 x 20 x 40 mm, built by extruding its outline."""
    from shapely.geometry import Polygon

    outline = Polygon([(0, 0), (60, 0), (60, 40), (45, 40), (45, 12), (15, 12), (15, 40), (0, 40)])
    mesh = trimesh.creation.extrude_polygon(outline, 20.0)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    return mesh


# ------------------------------------------------------------------------------ good files


@pytest.mark.parametrize("fmt", FORMATS)
def test_the_bottle_round_trips_through_every_format_from_bytes(fmt):
    bottle = get_object("pet_bottle_500ml_empty")
    result = import_mesh(_export(bottle.mesh, fmt), filename=f"bottle.{fmt}", mass_g=20.0)
    obj = result.object
    assert obj.name == "bottle" and obj.mass_g == 20.0 and "imported" in obj.tags and "light" in obj.tags
    assert obj.volume_mm3 == pytest.approx(bottle.volume_mm3, rel=1e-6)
    assert obj.size_mm == pytest.approx(bottle.size_mm, abs=1e-3)
    assert obj.mesh.is_watertight
    assert obj.mesh.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(obj.center_of_mass_mm, bottle.mesh.center_mass, atol=1e-3)


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_file_on_disk_imports_with_its_stem_as_the_name(tmp_path, fmt):
    path = tmp_path / f"My Box-2.{fmt}"
    path.write_bytes(_export(_box(), fmt))
    obj = import_mesh(path).object
    assert obj.name == "my_box_2"
    assert obj.size_mm == pytest.approx((40.0, 30.0, 20.0), abs=1e-6)
    assert obj.volume_mm3 == pytest.approx(24_000.0, rel=1e-9)


def test_a_mesh_off_the_origin_is_placed_on_its_base_centre():
    box = _box()
    box.apply_translation([100.0, -50.0, 33.0])
    obj = import_mesh(_export(box, "stl"), filename="moved.stl").object
    assert np.allclose(obj.mesh.bounds, [[-20.0, -15.0, 0.0], [20.0, 15.0, 20.0]], atol=1e-9)


def test_bytes_without_a_filename_are_recognised_by_their_content():
    for fmt in FORMATS:
        result = import_mesh(_export(_box(), fmt))
        assert result.object.volume_mm3 == pytest.approx(24_000.0, rel=1e-9), fmt


# ------------------------------------------------------------------------------------ units


@pytest.mark.parametrize(("largest", "units"), [(0.2, "m"), (0.999, "m"), (1.0, "cm"), (4.9, "cm"),
                                                (5.0, "mm"), (205.0, "mm")])
def test_the_unit_rule_reads_the_largest_extent(largest, units):
    assert infer_units(largest) == units


def test_a_point_two_unit_bottle_is_read_as_metres_and_says_so():
    bottle = get_object("pet_bottle_500ml_empty").mesh.copy()
    bottle.apply_scale(1e-3)
    result = import_mesh(_export(bottle, "stl"), filename="bottle_m.stl")
    assert result.object.size_mm[2] == pytest.approx(205.0, abs=1e-3)
    assert any("units inferred as 'm'" in m for m in result.messages)


@pytest.mark.parametrize(("units", "scale"), [("mm", 1.0), ("cm", 10.0), ("in", 25.4), ("m", 1000.0)])
def test_explicit_units_scale_the_mesh_to_mm(units, scale):
    box = _box(40.0 / scale, 30.0 / scale, 20.0 / scale)
    result = import_mesh(_export(box, "stl"), filename="b.stl", units=units)
    assert result.object.size_mm == pytest.approx((40.0, 30.0, 20.0), rel=1e-6)
    assert not any("inferred" in m for m in result.messages)


def test_an_unknown_unit_is_rejected_with_the_choices():
    with pytest.raises(ObjectError, match="units='furlong' is not allowed; choose one of: auto, mm, cm, m, in"):
        import_mesh(_export(_box(), "stl"), filename="b.stl", units="furlong")


# ------------------------------------------------------------------------------------- mass


def test_mass_from_the_default_density_is_reported():
    result = import_mesh(_export(_box(), "stl"), filename="b.stl")
    assert result.object.mass_g == pytest.approx(24.0 * 1.05)
    assert any("default density 1.05" in m for m in result.messages)


def test_mass_from_a_given_density_sets_the_inertia_of_a_solid_box():
    obj = import_mesh(_export(_box(), "stl"), filename="b.stl", density_g_per_cm3=2.0).object
    assert obj.mass_g == pytest.approx(48.0)
    m, x, y, z = obj.mass_kg, 0.040, 0.030, 0.020
    expected = np.diag([m * (y * y + z * z), m * (x * x + z * z), m * (x * x + y * y)]) / 12
    assert np.allclose(obj.inertia_kg_m2, expected, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"mass_g": 10.0, "density_g_per_cm3": 1.0}, "give mass_g or density_g_per_cm3, not both"),
    ({"mass_g": -3.0}, "mass_g=-3.0 must be a positive number of grams"),
    ({"mass_g": float("nan")}, "mass_g=nan must be a positive"),
    ({"density_g_per_cm3": 100.0}, "density_g_per_cm3=100.0 is out of range; allowed: 0.001 to 25"),
    ({"max_triangles": 0}, "max_triangles=0 must be a positive whole number"),
])
def test_bad_arguments_are_rejected_naming_the_value(kwargs, message):
    with pytest.raises(ObjectError, match=message.replace("(", r"\(")):
        import_mesh(_export(_box(), "stl"), filename="b.stl", **kwargs)


# ------------------------------------------------------------------------------- repairs


def test_an_open_box_missing_one_face_is_closed_and_the_repair_reported():
    box = _box()
    keep = box.face_normals[:, 0] > -0.5  # drop the two triangles of the -x face
    open_box = trimesh.Trimesh(box.vertices, box.faces[keep], process=False)
    assert not open_box.is_watertight
    result = import_mesh(_export(open_box, "stl"), filename="open_box.stl")
    assert result.object.mesh.is_watertight
    assert result.object.volume_mm3 == pytest.approx(24_000.0, rel=1e-9)
    assert any("filled 1 flat hole" in m for m in result.messages)


def test_an_inside_out_mesh_is_turned_right_side_out_and_reported():
    box = _box()
    inverted = trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False)
    result = import_mesh(_export(inverted, "obj"), filename="inside_out.obj")
    assert result.object.volume_mm3 == pytest.approx(24_000.0, rel=1e-9)
    assert any("right side out" in m for m in result.messages)


def test_inconsistent_winding_is_made_consistent_and_reported():
    box = _box()
    faces = box.faces.copy()
    faces[:3] = faces[:3, ::-1]
    result = import_mesh(_export(trimesh.Trimesh(box.vertices, faces, process=False), "ply"), filename="w.ply")
    assert result.object.volume_mm3 == pytest.approx(24_000.0, rel=1e-9)
    assert any("winding consistent" in m for m in result.messages)


# -------------------------------------------------------------------------- the bad corpus


def _sphere_with_a_ragged_hole() -> bytes:
    s = trimesh.creation.icosphere(3, 30.0)
    c = s.triangles_center
    keep = c[:, 2] + 0.02 * c[:, 0] ** 2 < 15.0  # a warped cut: not a flat missing face
    return _export(trimesh.Trimesh(s.vertices, s.faces[keep], process=False), "stl")


def _box_with_a_fin() -> bytes:
    box = _box()
    a, b = box.edges_unique[0]
    fin = np.vstack([box.faces, [[a, b, 8]]])
    return _export(trimesh.Trimesh(np.vstack([box.vertices, [[0.0, 0.0, 60.0]]]), fin, process=False), "stl")


def _flat_square() -> bytes:
    square = trimesh.Trimesh([[0, 0, 0], [100, 0, 0], [100, 100, 0], [0, 100, 0]], [[0, 1, 2], [0, 2, 3]])
    return _export(square, "stl")


BAD_FILES = {
    "empty.stl": (lambda: b"", "the file is empty"),
    "garbage.stl": (lambda: bytes(range(256)) * 3, "truncated binary STL"),
    "garbage.obj": (lambda: b"this is not a mesh\nat all\n", "holds no triangles"),
    "garbage.ply": (lambda: b"\x00\x01garbage" * 20, "unreadable PLY file"),
    "garbage.glb": (lambda: b"glTF" + bytes(40), "unreadable GLB file"),
    "truncated.stl": (lambda: _export(_box(), "stl")[:400], "header announces 12 triangles"),
    "cube.step": (lambda: b"ISO-10303-21;", "unknown format 'step'; allowed: .stl, .obj, .ply, .glb"),
    "ragged_hole.stl": (_sphere_with_a_ragged_hole, "open or non-manifold mesh that could not be repaired"),
    "fin.stl": (_box_with_a_fin, "open or non-manifold mesh that could not be repaired"),
    "huge.stl": (lambda: _export(_box(900.0, 300.0, 200.0), "stl"), "largest extent 900 mm (as mm) is outside"),
    "tiny.stl": (lambda: _export(_box(0.004, 0.003, 0.002), "stl"), "largest extent 4 mm (as m) is outside"),
    "flat.stl": (_flat_square, "zero volume"),
}


@pytest.mark.parametrize("filename", sorted(BAD_FILES))
def test_a_bad_file_gives_one_clear_line_naming_the_file(tmp_path, filename):
    make, message = BAD_FILES[filename]
    path = tmp_path / filename
    path.write_bytes(make())
    with pytest.raises(ObjectError) as info:
        import_mesh(path)
    text = str(info.value)
    assert text.startswith(str(path) + ": ") and message in text and "\n" not in text


def test_a_tiny_mesh_in_explicit_mm_is_too_small():
    with pytest.raises(ObjectError, match=r"tiny.stl: largest extent 2 mm \(as mm\) is outside the allowed 5 to 500"):
        import_mesh(_export(_box(2.0, 1.0, 1.0), "stl"), filename="tiny.stl", units="mm")


@pytest.mark.parametrize("fmt", FORMATS)
def test_more_triangles_than_the_limit_is_refused(fmt):
    ball = trimesh.creation.icosphere(4, 30.0)  # 5120 triangles
    with pytest.raises(ObjectError, match=f"ball.{fmt}: 5120 triangles is more than the limit of 1000"):
        import_mesh(_export(ball, fmt), filename=f"ball.{fmt}", max_triangles=1000)
    assert len(import_mesh(_export(ball, fmt), filename=f"ball.{fmt}").object.mesh.faces) == 5120


def test_a_binary_stl_over_the_limit_is_refused_from_its_header_before_parsing(monkeypatch):
    data = _export(trimesh.creation.icosphere(4, 30.0), "stl")

    def must_not_parse(*args, **kwargs):
        raise AssertionError("parsed a file its header already ruled out")

    monkeypatch.setattr(trimesh, "load", must_not_parse)
    with pytest.raises(ObjectError, match="ball.stl: 5120 triangles is more than the limit of 1000"):
        import_mesh(data, filename="ball.stl", max_triangles=1000)


def test_a_missing_file_is_an_object_error():
    with pytest.raises(ObjectError, match="nowhere.stl: no such file"):
        import_mesh("/nonexistent/nowhere.stl")


def test_an_unexpected_failure_inside_becomes_an_object_error(monkeypatch):
    def explode(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(trimesh.Trimesh, "merge_vertices", explode)
    with pytest.raises(ObjectError, match="b.stl: could not import: RuntimeError: boom"):
        import_mesh(_export(_box(), "stl"), filename="b.stl")


# ------------------------------------------------------------------------ collision pieces


def test_a_convex_import_collides_as_its_hull():
    pieces = import_mesh(_export(_box(), "stl"), filename="b.stl").object.collision_pieces()
    assert len(pieces) == 1 and pieces[0].volume == pytest.approx(24_000.0, rel=1e-9)


def test_a_concave_import_is_decomposed_once_and_cached_on_disk(tmp_path):
    u = _u_block()
    obj = import_mesh(_export(u, "stl"), filename="u.stl").object
    assert "concave" in obj.tags
    pieces = obj.collision_pieces()
    assert len(pieces) >= 2 and all(pc.is_convex for pc in pieces)
    slot_centre = np.array([[0.0, 0.0, 30.0]])  # the U's gap, above its 12 mm floor
    assert not obj.mesh.contains(slot_centre)[0]
    assert not any(pc.contains(slot_centre)[0] for pc in pieces)
    cached = list((tmp_path / "cache" / "vhacd").glob("*.npz"))
    assert len(cached) == 1
    collision._memory.clear()
    again = import_mesh(_export(u, "stl"), filename="u.stl").object.collision_pieces()
    assert [len(pc.vertices) for pc in again] == [len(pc.vertices) for pc in pieces]
    assert list((tmp_path / "cache" / "vhacd").glob("*.npz")) == cached


# -------------------------------------------------------------------------------------- CLI


def test_cli_objects_import_prints_the_object_and_the_notes(tmp_path, capsys):
    path = tmp_path / "box.obj"
    path.write_bytes(_export(_box(), "obj"))
    assert main(["objects", "import", str(path), "--mass-g", "12", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["object"]["mass_g"] == 12.0 and data["object"]["size_mm"] == [40.0, 30.0, 20.0]
    assert any("units inferred as 'mm'" in m for m in data["messages"])


def test_cli_objects_import_of_a_bad_file_exits_2_with_one_line(tmp_path, capsys):
    path = tmp_path / "empty.stl"
    path.write_bytes(b"")
    assert main(["objects", "import", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {path}: the file is empty\n"


def test_imported_file_path_is_a_path_object_too(tmp_path):
    path = Path(tmp_path) / "p.ply"
    path.write_bytes(_export(_box(), "ply"))
    assert import_mesh(path).object.volume_mm3 == pytest.approx(24_000.0, rel=1e-9)
