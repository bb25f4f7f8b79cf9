"""Printed parts: validity, golden numbers, field-keyed caching, and features measured on the geometry."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import manifold3d as m3d
import numpy as np
import pytest

from cad import layout as geo
from cad.check import check_part, reload_stl, stl_bytes
from cad.part import BUILDERS, PART_FIELDS, PART_NAMES, build_part, build_parts, clear_cache
from cad.primitive import checked
from studio.design import FIELD_SPECS, GripperDesign
from studio.errors import GeometryError

GOLDEN = Path(__file__).parent / "golden" / "cad_default.json"


@pytest.fixture(scope="module")
def design() -> GripperDesign:
    return GripperDesign()


@pytest.fixture(scope="module")
def parts(design):
    return build_parts(design, "draft")


@pytest.mark.parametrize("name", PART_NAMES)
def test_every_part_is_a_valid_watertight_solid_that_reloads_from_stl(parts, design, name):
    part = parts[name]
    c = check_part(part, design)
    assert c.status == "NoError"
    assert part.mesh.is_watertight and part.mesh.is_winding_consistent
    reloaded = reload_stl(stl_bytes(part.mesh))
    assert reloaded.is_watertight
    assert reloaded.volume == pytest.approx(part.volume_mm3, rel=1e-4)
    assert part.mesh.volume == pytest.approx(part.volume_mm3, rel=1e-6)


@pytest.mark.parametrize("name", PART_NAMES)
def test_every_part_lies_flat_on_the_bed_in_its_print_frame(parts, name):
    lo, _ = parts[name].mesh.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-4)
    on_bed = parts[name].mesh.vertices[:, 2] < 1e-4
    # a real face on the bed, not a point or an edge: at least 1 cm² of flat bottom
    faces_down = parts[name].mesh.faces[np.all(on_bed[parts[name].mesh.faces], axis=1)]
    area = parts[name].mesh.area_faces[np.all(on_bed[parts[name].mesh.faces], axis=1)].sum()
    assert len(faces_down) > 0 and area > (5.0 if name in ("carriage", "spool") else 100.0)


def _golden_numbers(parts) -> dict:
    return {n: {"volume_mm3": round(p.volume_mm3, 3), "extents_mm": [round(float(e), 4) for e in p.mesh.extents],
                "genus": p.genus} for n, p in parts.items()}


def test_default_design_parts_match_the_golden_numbers(parts):
    numbers = _golden_numbers(parts)
    if os.environ.get("UPDATE_GOLDEN") == "1":
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(json.dumps({"resolution": "draft", "parts": numbers}, indent=2) + "\n")
    golden = json.loads(GOLDEN.read_text())["parts"]
    assert set(golden) == set(numbers)
    for name, want in golden.items():
        got = numbers[name]
        assert got["genus"] == want["genus"], name
        assert got["volume_mm3"] == pytest.approx(want["volume_mm3"], rel=1e-4), name
        assert got["extents_mm"] == pytest.approx(want["extents_mm"], abs=1e-3), name


def test_print_resolution_parts_agree_with_draft_within_three_percent(parts, design):
    fine = build_parts(design, "print")
    for name in PART_NAMES:
        assert fine[name].mesh.is_watertight
        assert fine[name].genus == parts[name].genus
        assert fine[name].volume_mm3 == pytest.approx(parts[name].volume_mm3, rel=0.03)
        assert len(fine[name].mesh.faces) > len(parts[name].mesh.faces)


def test_live_parts_have_every_feature_of_draft_with_fewer_faces(parts, design):
    live = build_parts(design, "live")  # the view's parts while a slider moves on a busy server
    for name in PART_NAMES:
        assert live[name].mesh.is_watertight, name
        assert live[name].genus == parts[name].genus, name  # no hole or channel lost
        # coarser holes (a bore as a square) leave up to ~6 % more material than draft
        assert live[name].volume_mm3 == pytest.approx(parts[name].volume_mm3, rel=0.1), name
        assert np.allclose(live[name].mesh.extents, parts[name].mesh.extents, atol=0.5), name
        assert len(live[name].mesh.faces) < 0.85 * len(parts[name].mesh.faces), name
        assert np.array_equal(live[name].link_T_print, parts[name].link_T_print)


def test_a_part_s_print_pose_is_cached_by_its_fields_and_read_only(design):
    from cad.part import _link_T_print, link_T_print

    moved = design.replace(proximal_length_mm=50.0, link_thickness_mm=24.0)
    for d in (design, moved):
        for name in PART_NAMES:
            pose = link_T_print(d, name)
            assert np.array_equal(pose, _link_T_print(d, name)), name
            assert not pose.flags.writeable
    assert link_T_print(design, "distal") is link_T_print(design.replace(proximal_length_mm=50.0), "distal")
    with pytest.raises(GeometryError, match="unknown part 'thumb'"):
        link_T_print(design, "thumb")


class _Recorder:
    """A design stand-in that records which fields a builder reads."""

    def __init__(self, design: GripperDesign) -> None:
        object.__setattr__(self, "_design", design)
        object.__setattr__(self, "read", set())

    def __getattr__(self, name: str):
        if name in FIELD_SPECS:
            self.read.add(name)
        return getattr(self._design, name)


@pytest.mark.parametrize("name", PART_NAMES)
def test_each_builder_reads_only_the_fields_its_cache_key_lists(name):
    for design in (GripperDesign(), GripperDesign(link_thickness_mm=24.0, proximal_spring_nmm_per_rad=150.0,
                                                  link_width_mm=14.0, spool_radius_mm=9.0)):
        rec = _Recorder(design)
        BUILDERS[name](rec, "draft")  # type: ignore[arg-type]
        assert rec.read <= set(PART_FIELDS[name]), rec.read - set(PART_FIELDS[name])


def test_moving_one_slider_rebuilds_only_the_parts_that_read_that_field(design):
    before = build_parts(design, "draft")
    after = build_parts(design.replace(distal_length_mm=40.0), "draft")
    rebuilt = {n for n in PART_NAMES if after[n] is not before[n]}
    assert rebuilt == {"distal"}
    after = build_parts(design.replace(palm_width_mm=100.0), "draft")
    assert {n for n in PART_NAMES if after[n] is not before[n]} == {"palm"}
    assert build_part(design, "distal") is before["distal"]


def test_a_changed_field_changes_the_geometry_of_the_part_that_reads_it(design):
    a = build_part(design, "proximal")
    b = build_part(design.replace(proximal_length_mm=70.0), "proximal")
    assert b.mesh.extents[0] - a.mesh.extents[0] == pytest.approx(70.0 - design.proximal_length_mm, abs=1e-3)
    clear_cache()
    assert build_part(design, "proximal") is not a


def _section_loops(mesh, origin, normal):
    path = mesh.section(plane_origin=origin, plane_normal=normal)
    assert path is not None
    return path.discrete


def test_tongue_bore_turns_on_the_pin_with_the_print_clearance():
    for design in (GripperDesign(), GripperDesign(pin_diameter_mm=4.0, print_clearance_mm=0.4)):
        j = geo.joint_layout(design)
        for name in ("proximal", "distal"):
            mesh = build_part(design, name, "print").link_mesh()
            seat_r, seat_depth = geo.spring_seat(design, name)
            y = j.tongue_y0 + 0.5 * (seat_depth + j.pin_depth)
            radii = [np.hypot(lp[:, 0], lp[:, 2]) for lp in _section_loops(mesh, (0, y, 0), (0, 1, 0))]
            bore = [r for r in radii if r.max() < seat_r + 0.5]
            assert len(bore) == 1
            want = design.pin_diameter_mm / 2 + design.print_clearance_mm
            assert bore[0].max() == pytest.approx(want, abs=1e-3)
            assert bore[0].min() >= want * math.cos(math.pi / 24) - 1e-3


def test_pulley_groove_bottom_seats_the_tendon_centre_on_the_design_radius():
    for design in (GripperDesign(), GripperDesign(proximal_pulley_radius_mm=6.5, distal_pulley_radius_mm=7.5)):
        j = geo.joint_layout(design)
        for name, r, y in (("proximal", design.proximal_pulley_radius_mm, j.groove_y),
                           ("distal", design.distal_pulley_radius_mm, j.pass_y)):
            mesh = build_part(design, name, "print").link_mesh()
            pts = np.vstack(_section_loops(mesh, (0, y, 0), (0, 1, 0)))
            rho, alpha = np.hypot(pts[:, 0], pts[:, 2]), np.degrees(np.arctan2(pts[:, 2], pts[:, 0]))
            limit = getattr(design, f"{name}_joint_limit_deg")
            bore_r = design.pin_diameter_mm / 2 + design.print_clearance_mm
            # the groove's floor: section points between the bore and the pulley radius over the wrap angle
            floor = rho[(alpha > 5) & (alpha < limit) & (rho > bore_r + 0.1) & (rho < r)]
            want = r - design.tendon_diameter_mm / 2
            assert len(floor) > 10
            assert floor.max() == pytest.approx(want, abs=0.01)
            assert floor.min() >= want - 0.08
            # and the wall between groove floor and pin bore is at least the design's minimum wall
            assert floor.min() - bore_r >= design.min_wall_mm


def test_fork_gap_holds_the_tongue_with_the_clearance_on_each_side():
    design = GripperDesign()
    j = geo.joint_layout(design)
    knuckle = build_part(design, "knuckle", "print").link_mesh()
    z = design.knuckle_length_mm - 0.5 * j.slot_depth
    cheeks = _section_loops(knuckle, (0, 0, z), (0, 0, 1))
    ys = sorted((lp[:, 1].min(), lp[:, 1].max()) for lp in cheeks if lp[:, 1].max() - lp[:, 1].min() < j.width / 2)
    gap = ys[-1][0] - ys[0][1]
    tongue = build_part(design, "proximal", "print").link_mesh()
    loops = _section_loops(tongue, (0, 0, -0.5 * j.boss_r), (0, 0, 1))
    width = max(lp[:, 1].max() for lp in loops) - min(lp[:, 1].min() for lp in loops)
    assert gap - width == pytest.approx(2 * design.print_clearance_mm, abs=1e-4)
    assert ys[0][1] - ys[0][0] >= 2 * design.min_wall_mm - 1e-6  # cheek walls


def test_spool_has_a_d_shaft_hole_for_the_motor_shaft():
    design = GripperDesign(motor_shaft_diameter_mm=4.0, spool_radius_mm=8.0)
    spool = build_part(design, "spool", "print")
    loops = _section_loops(spool.mesh, (0, 0, spool.mesh.bounds[1][2] / 2 + 0.7), (0, 0, 1))
    r = [np.hypot(lp[:, 0], lp[:, 1]) for lp in loops]
    hole = min(r, key=lambda a: a.max())
    hole_pts = min(loops, key=lambda lp: np.hypot(lp[:, 0], lp[:, 1]).max())
    assert hole.max() == pytest.approx(2.0 + design.print_clearance_mm / 2, abs=1e-3)
    assert hole_pts[:, 0].max() == pytest.approx(2.0 - 4.0 / 6 + design.print_clearance_mm / 2, abs=1e-3)
    outer = max(r, key=lambda a: a.max())
    assert outer.max() >= design.spool_radius_mm


def test_palm_holds_both_motors_in_pockets_and_is_symmetric_under_a_half_turn():
    design = GripperDesign()
    palm = build_part(design, "palm", "draft").link_mesh()
    turned = palm.copy()
    turned.apply_transform(np.diag([-1.0, -1.0, 1.0, 1.0]))
    assert np.allclose(np.sort(palm.vertices, axis=0), np.sort(turned.vertices, axis=0), atol=1e-3)
    dr = geo.drive(design)
    xs, _, zs = dr.spool_centre
    # a ray parallel to the motor axis, 5 mm off it, enters the open pocket and meets nothing until
    # the gearbox wall at the motor's face; on the axis itself it passes the shaft hole and the spool
    # cavity and leaves through the spool's access tunnel
    x = -design.palm_width_mm / 2 + xs
    hit, _, _ = palm.ray.intersects_location(np.array([[x, 200.0, zs + 5.0]]), np.array([[0.0, -1.0, 0.0]]))
    assert hit[:, 1].max() == pytest.approx(dr.motor_y0, abs=1e-3)
    hit, _, _ = palm.ray.intersects_location(np.array([[x, 200.0, zs]]), np.array([[0.0, -1.0, 0.0]]))
    assert len(hit) == 0


def test_invalid_solid_status_becomes_a_geometry_error_naming_the_part():
    bad = m3d.Manifold(m3d.Mesh(vert_properties=np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32),
                                tri_verts=np.array([[0, 1, 2]], np.uint32)))
    assert bad.status() != m3d.Error.NoError
    with pytest.raises(GeometryError, match="'palm'.*NotManifold"):
        checked(bad, "palm")


def test_unknown_part_and_resolution_are_refused_with_the_allowed_values(design):
    with pytest.raises(GeometryError, match="palm, knuckle"):
        build_part(design, "thumb")
    with pytest.raises(GeometryError, match="draft, print"):
        build_parts(design, "ultra")


def test_hall_magnet_pocket_sits_on_the_joint_axis_facing_a_pcb_slot_behind_one_minimum_wall():
    design = GripperDesign(magnet_diameter_mm=5.0, magnet_thickness_mm=2.5)
    j = geo.joint_layout(design)
    tongue = build_part(design, "proximal", "print").link_mesh()
    loops = _section_loops(tongue, (0, j.tongue_y1 - 0.5 * j.magnet_depth, 0), (0, 1, 0))
    pocket = [np.hypot(lp[:, 0], lp[:, 2]) for lp in loops if np.hypot(lp[:, 0], lp[:, 2]).max() < 4.0]
    assert len(pocket) == 1
    assert pocket[0].max() == pytest.approx(2.5 + design.print_clearance_mm / 2, abs=1e-3)
    # on the axis, from outside the knuckle's sensor cheek: PCB slot floor, then the wall, then the fork gap
    knuckle = build_part(design, "knuckle", "print").link_mesh()
    z = design.knuckle_length_mm
    hits, _, _ = knuckle.ray.intersects_location(np.array([[0.0, 100.0, z + 0.3]]), np.array([[0.0, -1.0, 0.0]]))
    ys = np.sort(hits[:, 1])[::-1]
    assert ys[0] == pytest.approx(j.width / 2 - j.pcb_depth, abs=1e-4)  # slot floor
    assert ys[0] - ys[1] == pytest.approx(design.min_wall_mm, abs=1e-4)  # wall facing the magnet
    assert ys[1] == pytest.approx(j.gap_y1, abs=1e-4)


def _free_path_volume(design: GripperDesign, name: str, a, b) -> float:
    """Volume of part material a tendon of the design's diameter would cut along a -> b (link frame)."""
    from cad.primitive import apply, capsule

    part = build_part(design, name, "print")
    solid = apply(part.manifold, part.link_T_print)
    return (solid ^ capsule(a, b, design.tendon_diameter_mm / 2 - 0.01, "print")).volume()


@pytest.mark.parametrize("design", [GripperDesign(), GripperDesign(link_thickness_mm=24.0, knuckle_length_mm=28.0,
                                                                   proximal_pulley_radius_mm=10.0)])
def test_a_tendon_of_the_design_diameter_runs_freely_through_every_routing_channel(design):
    j = geo.joint_layout(design)
    dr = geo.drive(design)
    od = dr.bearing[2]
    r1, r2 = design.proximal_pulley_radius_mm, design.distal_pulley_radius_mm
    r_pass = geo.pass_radius_mm(design)
    z_in, z_gap = dr.channel[5] - 0.5, dr.fork_bottom_z + 0.5
    routes = [
        ("knuckle", (dr.carriage_x + od / 2, j.groove_y, z_in), (r1, j.groove_y, z_gap)),  # branch 1
        ("knuckle", (dr.carriage_x - od / 2, j.pass_y, z_in), (r_pass, j.pass_y, z_gap)),  # branch 2
        ("proximal", (r1, j.groove_y, -j.thickness), (r1, j.groove_y, 0.0)),  # into the proximal groove
        ("proximal", (r_pass, j.pass_y, -j.thickness), (r_pass, j.pass_y, 0.0)),  # branch 2 enters the link
        ("proximal", (r_pass, j.pass_y, 0.0), (r2, j.pass_y, design.proximal_length_mm)),  # through the link
        ("distal", (r2, j.pass_y, -j.thickness), (r2, j.pass_y, 0.0)),  # into the distal groove
    ]
    for name, a, b in routes:
        assert _free_path_volume(design, name, a, b) < 1e-6, (name, a, b)
    # and the same path shifted out of its channel does cut material: the check can fail
    assert _free_path_volume(design, "proximal", (0.0, j.pass_y, 20.0), (0.0, j.pass_y, 30.0)) > 1.0


def test_fork_slot_bottom_corners_are_filleted_not_sharp():
    design = GripperDesign()
    j = geo.joint_layout(design)
    knuckle = build_part(design, "knuckle", "print").link_mesh()
    pts = np.vstack(_section_loops(knuckle, (-j.thickness / 2 + 1.0, 0, 0), (1, 0, 0)))
    bottom = design.knuckle_length_mm - j.slot_depth
    fillet = min(1.5, 0.35 * (j.gap_y1 - j.gap_y0))
    for corner_y, inward in ((j.gap_y0, 1.0), (j.gap_y1, -1.0)):
        dy = (pts[:, 1] - corner_y) * inward
        dz = pts[:, 2] - bottom
        on_arc = (dy > 0.05 * fillet) & (dy < 0.95 * fillet) & (dz > 0.05 * fillet) & (dz < 0.95 * fillet)
        assert on_arc.sum() >= 3
        assert not np.any((np.abs(dy) < 1e-6) & (np.abs(dz) < 1e-6))  # no vertex at the sharp corner
