"""Print checks, bill of materials, exports (STL, 3MF, zip, files) and the `studio export` command."""

from __future__ import annotations

import csv
import io
import json
import math
import zipfile

import numpy as np
import pytest
import trimesh

import cad.export as export_mod
from cad import layout as geo
from cad.bom import bill_of_materials, bom_csv, bom_markdown, tendon_route
from cad.check import check_parts, pla_mass_g, reload_stl
from cad.export import export_3mf_plates, export_all, export_stl_bytes, export_zip_bytes, plate_layouts
from cad.part import PART_NAMES, build_part
from studio.cli import main
from studio.design import GripperDesign
from studio.errors import GeometryError


@pytest.fixture(scope="module")
def design() -> GripperDesign:
    return GripperDesign()


def test_default_parts_pass_every_print_check_on_the_default_bed(design):
    checks = check_parts(design, "draft")
    assert set(checks) == set(PART_NAMES)
    for c in checks.values():
        assert c.ok, c
        assert c.mass_g > 0 and c.volume_mm3 > 0
        assert all(s > 0 for s in c.size_mm)


def test_a_small_bed_refuses_the_palm_but_keeps_the_fingers(design):
    small = design.replace(bed_x_mm=100.0, bed_y_mm=100.0)
    checks = check_parts(small, "draft")
    assert not checks["palm"].fits_bed
    assert all(checks[n].fits_bed for n in ("knuckle", "proximal", "distal", "carriage", "spool"))


def test_bed_fit_allows_turning_a_part_in_the_bed_plane():
    # a 200 mm-wide palm does not fit 205 x 120 axis-aligned in y, but does once turned
    design = GripperDesign(palm_width_mm=140.0, bed_x_mm=120.0, bed_y_mm=205.0)
    c = check_parts(design, "draft")["palm"]
    assert c.size_mm[0] > 120.0 and c.fits_bed


def test_pla_mass_counts_shells_solid_and_infill_partly():
    d = GripperDesign(pla_density_g_per_cm3=1.25, infill_ratio=0.2, shell_thickness_mm=1.0)
    assert pla_mass_g(10_000.0, 2_000.0, d) == pytest.approx(1.25e-3 * (2_000.0 + 0.2 * 8_000.0))
    assert pla_mass_g(10_000.0, 2_000.0, d.replace(infill_ratio=1.0)) == pytest.approx(12.5)
    assert pla_mass_g(1_000.0, 5_000.0, d) == pytest.approx(1.25)  # all shell


def test_bill_of_materials_lists_every_bought_part_in_gripper_quantities(design):
    items = {(it.item): it for it in bill_of_materials(design)}
    assert items["joint pin"].quantity == 4 and "Ø3" in items["joint pin"].spec
    assert items["ball bearing"].quantity == 2
    assert items["proximal torsion spring"].quantity == items["distal torsion spring"].quantity == 2
    assert items["magnet"].quantity == items["hall angle sensor IC"].quantity == 4
    assert items["DC gearmotor"].quantity == 2
    assert sum(it.quantity for it in bill_of_materials(design) if it.item == "screw") == 12
    rows = list(csv.DictReader(io.StringIO(bom_csv(bill_of_materials(design)))))
    assert len(rows) == len(bill_of_materials(design)) and rows[0]["item"] == "joint pin"
    md = bom_markdown(bill_of_materials(design))
    assert md.count("\n|") == len(rows) + 2  # header, rule, one row per item


@pytest.mark.parametrize("joint", ["proximal", "distal"])
def test_torsion_springs_wind_the_design_rate_and_fit_their_seats(design, joint):
    s = geo.torsion_spring(design, joint)
    rate = geo.SPRING_E_N_PER_MM2 * s.wire_mm**4 / (64 * s.mean_diameter_mm * s.coils)
    assert rate == pytest.approx(getattr(design, f"{joint}_spring_nmm_per_rad"))
    assert s.fits and s.mean_diameter_mm - s.wire_mm >= design.pin_diameter_mm


def test_tendon_length_follows_the_routing_through_the_proximal_link(design):
    a = tendon_route(design)
    b = tendon_route(design.replace(proximal_length_mm=design.proximal_length_mm + 10.0))
    assert 9.9 < b.pulley_total_mm - a.pulley_total_mm <= 10.0 + 1e-9
    assert b.motor_total_mm == pytest.approx(a.motor_total_mm)
    wraps = dict(a.pulley_segments_mm)
    assert wraps["proximal pulley wrap to anchor"] == pytest.approx(
        design.proximal_pulley_radius_mm * math.radians(design.proximal_joint_limit_deg + 20))


@pytest.mark.parametrize("name", PART_NAMES)
def test_stl_export_is_binary_millimetres_and_reloads_watertight(design, name):
    data = export_stl_bytes(design, name, "draft")
    assert len(data) == 84 + 50 * len(build_part(design, name, "draft").mesh.faces)  # binary layout
    mesh = reload_stl(data)
    assert mesh.is_watertight
    assert mesh.extents == pytest.approx(build_part(design, name, "draft").mesh.extents, abs=1e-4)


def _plate_boxes(data: bytes) -> list[np.ndarray]:
    """World bounds of every part on one 3MF plate, checked to stand on the bed."""
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        model = z.read("3D/3dmodel.model").decode()
    assert 'unit="millimeter"' in model
    scene = trimesh.load(io.BytesIO(data), file_type="3mf")
    boxes = []
    for node in scene.graph.nodes_geometry:
        t, geom = scene.graph[node]
        m = scene.geometry[geom].copy()
        m.apply_transform(t)
        assert m.bounds[0][2] == pytest.approx(0.0, abs=1e-4)
        boxes.append(m.bounds)
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            a, b = boxes[i], boxes[j]
            assert np.any(a[1][:2] <= b[0][:2] + 1e-6) or np.any(b[1][:2] <= a[0][:2] + 1e-6)
    return boxes


def test_3mf_plate_holds_every_printed_part_once_per_copy_in_millimetres_without_overlap(design):
    plates = export_3mf_plates(design, "draft")
    assert list(plates) == ["gripper_plate.3mf"]
    boxes = _plate_boxes(plates["gripper_plate.3mf"])
    assert len(boxes) == 11
    assert sum(len(p) for p in plate_layouts(design, "draft")) == 11


def test_a_small_bed_gets_several_plates_each_inside_the_bed():
    design = GripperDesign().replace(bed_x_mm=150.0, bed_y_mm=150.0, palm_width_mm=120.0)
    plates = export_3mf_plates(design, "draft")
    assert len(plates) >= 2 and list(plates)[0] == "gripper_plate_1.3mf"
    total = 0
    for data in plates.values():
        boxes = _plate_boxes(data)
        total += len(boxes)
        lo = np.min([b[0] for b in boxes], axis=0)
        hi = np.max([b[1] for b in boxes], axis=0)
        assert lo[0] >= -1e-6 and lo[1] >= -1e-6
        assert hi[0] <= 150.0 + 1e-6 and hi[1] <= 150.0 + 1e-6
    assert total == 11


def test_a_part_larger_than_the_bed_is_refused_with_its_size_and_the_beds():
    design = GripperDesign().replace(bed_x_mm=100.0, bed_y_mm=100.0, palm_width_mm=120.0)
    with pytest.raises(GeometryError, match=r"part 'palm' .* does not fit the bed \(100 x 100"):
        plate_layouts(design, "draft")


def test_zip_bundle_carries_stls_plate_urdf_bom_and_the_design(design):
    with zipfile.ZipFile(io.BytesIO(export_zip_bytes(design, "draft"))) as z:
        names = set(z.namelist())
        assert {f"stl/{n}.stl" for n in PART_NAMES} <= names
        assert {"gripper_plate.3mf", "urdf/gripper.urdf", "bom.csv", "bom.md", "design.toml"} <= names
        assert any(n.startswith("urdf/meshes/") for n in names)
        assert "proximal_length_mm = 58.4" in z.read("design.toml").decode()
        assert "#define GS_STILL_BAND_RAD" in z.read("firmware/grasp_estimator.h").decode()
        assert json.loads(z.read("firmware/grasp_estimator.json"))["mechanism"] == design.mechanism


def test_export_all_writes_atomically_and_a_failure_leaves_no_file(design, tmp_path, monkeypatch):
    written = export_all(design, tmp_path / "ok", ["stl", "urdf"], "draft")
    assert {w.kind for w in written} == {"stl", "urdf", "urdf-mesh"}
    assert all(w.path.is_file() and w.path.stat().st_size == w.size_bytes for w in written)
    assert not list((tmp_path / "ok").rglob("*.tmp"))

    def broken(*args, **kwargs):
        raise GeometryError("plate failed")

    monkeypatch.setattr(export_mod, "export_3mf_plates", broken)
    with pytest.raises(GeometryError):
        export_all(design, tmp_path / "bad", ["stl", "3mf"], "draft")
    assert not (tmp_path / "bad").exists() or not any((tmp_path / "bad").rglob("*"))
    with pytest.raises(GeometryError, match="choose from"):
        export_all(design, tmp_path / "bad", ["step"], "draft")


def test_studio_export_writes_files_and_reports_part_figures_as_json(tmp_path, capsys):
    out = tmp_path / "export"
    rc = main(["export", "--set", "distal_length_mm=40", "--out", str(out), "--format", "stl,3mf",
               "--resolution", "draft", "--json"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert (out / "stl" / "distal.stl").is_file() and (out / "gripper_plate.3mf").is_file()
    assert {f["kind"] for f in data["files"]} == {"stl", "3mf"}
    distal = data["parts"]["distal"]
    assert distal["mass_g"] > 0 and distal["stl_watertight"]
    assert max(distal["size_mm"]) == pytest.approx(build_part(GripperDesign(distal_length_mm=40.0), "distal",
                                                              "draft").mesh.extents.max(), abs=1e-4)


def test_studio_export_prints_a_table_of_written_files(tmp_path, capsys):
    assert main(["export", "--out", str(tmp_path), "--format", "urdf", "--resolution", "draft"]) == 0
    text = capsys.readouterr().out
    assert "gripper.urdf" in text and "mass" in text and "palm" in text


@pytest.mark.parametrize("argv, message", [
    (["--set", "proximal_length_mm=600"], "proximal_length_mm"),
    (["--set", "no_such_field=1"], "no_such_field"),
    (["--format", "step"], "step"),
])
def test_studio_export_refuses_bad_input_with_exit_code_2_and_writes_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "never"
    assert main(["export", "--out", str(out), "--resolution", "draft", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and message in err and err.count("\n") == 1
    assert not out.exists()
