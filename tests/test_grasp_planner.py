"""The batched closing, the slicing and the object-slicing planner, on primitives with known geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from objects.library import get_object, object_names
from studio.design import MECHANISMS, GripperDesign
from studio.errors import GraspError
from studio.grasp.closing import ClosingModel, close_outlines, link_rectangles
from studio.grasp.planner import aperture_mm, plan_grasps
from studio.grasp.slicing import principal_axes, slice_mesh
from studio.planar import FingerGeometry, circle_outline, close_against_outline, resample_outline

#: Open stops at parallel, for the checks whose hand-worked premises assume it.
PARALLEL = GripperDesign(proximal_open_stop_deg=0.0)
RADIUS = 30.0
HEIGHT = 120.0
CIRCLES = [(32.5, (0.0, 34.5)), (25.0, (0.0, 27.0)), (20.0, (0.0, 60.0)), (30.0, (5.0, 40.0)),
           (15.0, (-8.0, 90.0)), (28.0, (0.0, 100.0))]


def upright_cylinder(radius: float = RADIUS, height: float = HEIGHT) -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=96)
    mesh.apply_translation([0.0, 0.0, height / 2])
    mesh.metadata["name"] = "cylinder"
    return mesh


def batch_of(outlines):
    pts, nrm, seg = [], [], []
    for i, poly in enumerate(outlines):
        p, n = resample_outline(poly, 0.5)
        pts.append(p)
        nrm.append(n)
        seg.append(np.full(len(p), i))
    return np.concatenate(pts), np.concatenate(nrm), np.concatenate(seg)


def assert_no_link_sinks_in_and_contacts_lie_on_their_links(design, poly, closing, tol_mm=1.0):
    """At the end of a closing no outline point lies deeper than tol_mm inside a link, and each
    contact point lies on its link's rectangle (within tol_mm)."""
    pts, _ = resample_outline(poly, 0.5)
    h = design.link_thickness_mm / 2
    for f in (0, 1):
        frames = FingerGeometry.from_design(design, f).link_frames(closing.final_q_rad[f])
        for start, d, n, length in frames:
            rel = pts - start
            along, across = rel @ d, rel @ n
            deep = (along > tol_mm) & (along < length - tol_mm) & (np.abs(across) < h - tol_mm)
            assert not deep.any(), (f, closing.end_reason)
    for c in closing.contacts:
        start, d, n, length = FingerGeometry.from_design(design, c.finger).link_frames(
            closing.final_q_rad[c.finger])[("proximal", "distal").index(c.link)]
        rel = c.point_mm - start
        assert -tol_mm <= rel @ d <= length + tol_mm and abs(rel @ n) <= h + tol_mm


@pytest.mark.parametrize("mechanism", MECHANISMS)
def test_the_closing_stops_each_link_on_the_outline_for_every_mechanism(mechanism):
    design = GripperDesign(mechanism=mechanism)
    touched = 0
    for r, c in CIRCLES:
        poly = circle_outline(r, c)
        closing = close_against_outline(design, poly)
        assert not closing.initial_overlap
        assert_no_link_sinks_in_and_contacts_lie_on_their_links(design, poly, closing)
        for contact in closing.contacts:
            assert np.linalg.norm(contact.point_mm - np.array(c)) == pytest.approx(r, abs=1.0)
        touched += bool(closing.contacts)
    assert touched >= len(CIRCLES) - 1


def test_the_batched_closing_of_many_outlines_equals_each_closed_alone():
    design = GripperDesign()
    outlines = [circle_outline(r, c) for r, c in CIRCLES]
    batch = close_outlines(design, *batch_of(outlines), len(outlines))
    for i, poly in enumerate(outlines):
        alone = close_against_outline(design, poly)
        mine = {(f, ("proximal", "distal")[k]) for f, k in zip(*np.nonzero(batch.contact_mask[i]), strict=True)}
        assert mine == alone.contact_links()
        np.testing.assert_allclose(batch.q_final_rad[i], alone.final_q_rad, atol=1e-9)


def random_outline(rng: np.random.Generator) -> np.ndarray:
    """An ellipse, a rectangle or a random convex-ish heptagon, turned and placed between the fingers."""
    kind = rng.integers(3)
    if kind == 0:
        t = np.linspace(0, 2 * np.pi, 80, endpoint=False)
        poly = np.c_[rng.uniform(8, 34) * np.cos(t), rng.uniform(8, 34) * np.sin(t)]
    elif kind == 1:
        a, b = rng.uniform(8, 34, 2)
        poly = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    else:
        t = np.sort(rng.uniform(0, 2 * np.pi, 7))
        r = rng.uniform(10, 32, 7)
        poly = np.c_[r * np.cos(t), r * np.sin(t)]
    ang = rng.uniform(0, np.pi)
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    return poly @ rot.T + [rng.uniform(-12, 12), rng.uniform(15, 110)]


@pytest.mark.parametrize("mechanism", MECHANISMS)
def test_the_closing_stops_each_link_on_random_outlines(mechanism):
    design = GripperDesign(mechanism=mechanism)
    rng = np.random.default_rng(7)
    compared = 0
    for _ in range(15):
        poly = random_outline(rng)
        closing = close_against_outline(design, poly)
        if closing.initial_overlap:
            continue
        compared += 1
        assert_no_link_sinks_in_and_contacts_lie_on_their_links(design, poly, closing)
    assert compared >= 5


def test_a_distal_contact_stops_the_finger_in_the_planar_closing():
    # a small object far from the palm: the distal links touch first and the proximals stay put
    result = close_against_outline(GripperDesign(), circle_outline(28.0, (0.0, 100.0)))
    assert result.contact_links() == {(0, "distal"), (1, "distal")}
    assert result.end_reason == ("distal contact stops the finger",) * 2
    outline, _ = resample_outline(circle_outline(28.0, (0.0, 100.0)), 0.5)
    model = ClosingModel.from_design(GripperDesign())
    rects = link_rectangles(model, result.final_q_rad)
    # no link has sunk into the object (beyond the sampling of the contact search)
    for f in (0, 1):
        for k in (0, 1):
            r = rects[f, k]
            centre = r.mean(axis=0)
            assert np.min(np.linalg.norm(outline - centre, axis=1)) > 1.0


def test_the_free_path_follows_the_mechanism_and_ends_at_the_stops():
    design = GripperDesign()
    model = ClosingModel.from_design(design)
    free = close_against_outline(design, None)
    np.testing.assert_allclose(model.path_q_rad[-1], free.final_q_rad[0], atol=1e-6)
    assert np.all(np.diff(model.path_q_rad, axis=0) >= -1e-12)


def test_principal_axes_of_a_box_are_its_edges_with_the_long_axis_first():
    box = trimesh.creation.box(extents=[40.0, 100.0, 60.0])
    axes = np.abs(principal_axes(box))
    np.testing.assert_allclose(axes, [[0, 1, 0], [0, 0, 1], [1, 0, 0]], atol=1e-9)


def test_an_upright_cylinder_is_sliced_horizontally_into_circles():
    slices = slice_mesh(upright_cylinder())
    horizontal = [s for s in slices if abs(s.normal[2]) > 0.999]
    assert len(horizontal) >= 10
    for s in horizontal:
        centre = s.points_mm.mean(axis=0)
        np.testing.assert_allclose(np.linalg.norm(s.points_mm - centre, axis=1), RADIUS, atol=0.2)
        assert s.min_width_mm == pytest.approx(2 * RADIUS, abs=0.5)


@pytest.mark.parametrize("mesh", [upright_cylinder(), trimesh.creation.icosphere(3, 35.0),
                                  trimesh.creation.box(extents=[40.0, 70.0, 110.0])])
def test_slab_outline_points_lifted_to_3d_lie_on_the_mesh_surface(mesh):
    for s in slice_mesh(mesh, 20.0):
        p = s.points_mm[::4]
        local = np.stack([p[:, 0], p[:, 1], np.zeros(len(p)), np.ones(len(p))])
        lifted = (s.to_3d @ local)[:3].T + s.depth_mm[::4, None] * s.normal
        _, dist, _ = trimesh.proximity.closest_point(mesh, lifted)
        assert dist.max() < 1e-6


def test_the_slab_outline_is_the_widest_section_within_the_finger_width():
    cone = trimesh.creation.cone(radius=40.0, height=80.0, sections=96)
    plain = {round(s.offset_mm, 3): s for s in slice_mesh(cone) if abs(s.normal[2]) > 0.999}
    slab = {round(s.offset_mm, 3): s for s in slice_mesh(cone, 20.0) if abs(s.normal[2]) > 0.999}
    com_z = cone.center_mass[2]
    common = sorted(off for off in set(plain) & set(slab) if com_z + off >= 10.0)  # the slab is inside
    assert len(common) >= 3
    for off in common:
        # the cone's radius grows 0.5 mm per mm downwards; a 20 mm slab reaches 10 mm lower
        assert slab[off].min_width_mm == pytest.approx(plain[off].min_width_mm + 10.0, abs=0.3)
        assert np.all(slab[off].depth_mm == pytest.approx(-10.0))


@pytest.fixture(scope="module")
def centred_cylinder_grasps():
    return plan_grasps(GripperDesign(), upright_cylinder(), num_grasps=40, seed=0, lateral_offset_ratio=0.0)


@pytest.fixture(scope="module")
def parallel_cylinder_grasps():
    """Open stops at parallel: the splayed default reaches over the rim (tip contacts on the top face) and
    its distals, starting 20° ahead of the proximals' closing, touch first on this cylinder."""
    return plan_grasps(PARALLEL, upright_cylinder(), num_grasps=40, seed=0, lateral_offset_ratio=0.0)


def test_a_centred_cylinder_gives_symmetric_enveloping_grasps_on_all_four_links(parallel_cylinder_grasps):
    grasps = parallel_cylinder_grasps
    assert len(grasps) == 40
    four = [g for g in grasps if g.contact_links() == {(0, "proximal"), (0, "distal"), (1, "proximal"),
                                                      (1, "distal")}]
    assert len(four) >= 3
    circles = [g for g in grasps if abs(g.object_T_gripper[2, 1]) > 0.999]  # horizontal slices
    assert len(circles) >= 10
    for g in circles:
        # a circle centred between identical fingers: both fingers close alike
        np.testing.assert_allclose(g.q_final_rad[0], g.q_final_rad[1], atol=math.radians(1.0))
        assert sorted(g.contact_link[g.contact_finger == 0]) == sorted(g.contact_link[g.contact_finger == 1])
    for g in four:
        assert g.quality.force_closure and g.quality.volume > 0


def test_planned_contacts_lie_on_the_cylinder_and_push_towards_its_axis(parallel_cylinder_grasps):
    for g in parallel_cylinder_grasps:
        p = g.contact_points_mm
        radial = np.linalg.norm(p[:, :2], axis=1)
        np.testing.assert_allclose(radial, RADIUS, atol=1.0)
        assert np.all((p[:, 2] >= -1e-6) & (p[:, 2] <= HEIGHT + 1e-6))
        inward = -p[:, :2] / radial[:, None]
        along_inward = np.einsum("ij,ij->i", g.contact_normals[:, :2], inward)
        # the normals are the outline's, in the closing plane (the plane normal is the gripper's y)
        np.testing.assert_allclose(g.contact_normals @ g.object_T_gripper[:3, 1], 0.0, atol=1e-9)
        assert np.all(along_inward > 0.0)
        # on a circle, and on a vertical slab that holds the axis, the outline's normal is radial
        horizontal = abs(g.object_T_gripper[2, 1]) > 0.999
        holds_axis = abs(g.slice_offset_mm) <= GripperDesign().link_width_mm / 2
        if horizontal or holds_axis:
            side_wall = (p[:, 2] > 1.0) & (p[:, 2] < HEIGHT - 1.0)
            assert np.all(along_inward[side_wall] > 0.99)


def _cad_gripper_lowest_z(design, grasp, q):
    """Lowest object-frame z of every printed part (palm, knuckles, links) posed at joint angles q."""
    from cad.assembly import COLLISION_BODIES, INSTANCES, assemble
    from cad.part import build_parts

    parts = build_parts(design, "draft")
    poses = assemble(design, q)
    lowest = math.inf
    for name in COLLISION_BODIES:
        v = np.asarray(parts[INSTANCES[name]].mesh.vertices)
        T = grasp.object_T_gripper @ poses[name]
        lowest = min(lowest, float((v @ T[2, :3] + T[2, 3]).min()))
    return lowest


def _grasps_on_small_and_lying_objects():
    design = GripperDesign()
    out = []
    for name in ("golf_ball", "foam_brick", "pet_bottle_500ml_empty", "mustard_bottle"):
        out += plan_grasps(design, get_object(name), num_grasps=8, seed=3)
    return out


def test_no_printed_part_of_a_planned_gripper_dips_below_the_table(centred_cylinder_grasps):
    """Checked on the CAD meshes (what the simulation loads), not on the planner's own model:
    the palm with its motors and flange boss, the knuckles, and the links along the closing."""
    design = GripperDesign()
    grasps = centred_cylinder_grasps + _grasps_on_small_and_lying_objects()
    assert len(grasps) > 40
    for g in grasps:
        for q in (g.q_history_rad[0], g.q_history_rad[len(g.q_history_rad) // 2], g.q_final_rad):
            assert _cad_gripper_lowest_z(design, g, q) >= -0.3  # mm: the chord of a draft-resolution round end


def test_small_objects_on_the_table_are_pinched_from_above():
    """A golf ball is lower than the palm is wide: only grasps from above, with the fingertips
    reaching down past it, keep the palm off the table (the simulation's top approach does the same)."""
    grasps = plan_grasps(GripperDesign(), get_object("golf_ball"), num_grasps=10, seed=0)
    assert len(grasps) == 10
    for g in grasps:
        assert g.object_T_gripper[2, 2] < -0.5  # the gripper's approach axis points down
        assert g.palm_gap_mm > 50.0


def test_the_gripper_pose_is_a_rigid_transform_with_joint_axes_along_the_slice_normal(centred_cylinder_grasps):
    for g in centred_cylinder_grasps:
        R = g.object_T_gripper[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0)
        # every contact lies within half a link width of the closing plane
        local = (g.contact_points_mm - g.object_T_gripper[:3, 3]) @ R
        assert np.all(np.abs(local[:, 1]) <= GripperDesign().link_width_mm / 2 + 1e-6)


def test_free_motion_samples_end_before_the_first_contact(centred_cylinder_grasps):
    for g in centred_cylinder_grasps[:10]:
        for f in (0, 1):
            free = g.free_mask[:, f]
            assert free.any()
            first_blocked = np.argmin(free) if not free.all() else len(free)
            assert free[:first_blocked].all() and not free[first_blocked:].any()
            q = g.q_history_rad[:, f]
            assert np.all(q[free, 0] <= g.q_final_rad[f, 0] + 1e-9)


def test_planning_is_deterministic_for_a_seed_and_changes_with_it():
    design = GripperDesign()
    a = plan_grasps(design, upright_cylinder(), num_grasps=12, seed=5)
    b = plan_grasps(design, upright_cylinder(), num_grasps=12, seed=5)
    c = plan_grasps(design, upright_cylinder(), num_grasps=12, seed=6)
    assert len(a) == len(b) == 12
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.object_T_gripper, y.object_T_gripper)
        np.testing.assert_array_equal(x.contact_points_mm, y.contact_points_mm)
        assert x.quality.volume == y.quality.volume
    assert any(not np.array_equal(x.object_T_gripper, y.object_T_gripper) for x, y in zip(a, c, strict=False))


def test_coupled_fingers_stop_at_their_first_contact_so_no_finger_touches_twice():
    grasps = plan_grasps(GripperDesign(mechanism="coupled"), upright_cylinder(), num_grasps=20, seed=1)
    assert grasps
    for g in grasps:
        assert np.bincount(g.contact_finger, minlength=2).max() == 1
        assert g.quality.volume == 0.0  # two point contacts: not 6-D


def test_an_object_wider_than_the_aperture_gets_no_grasp():
    # open to parallel: splayed fingers can pinch a wide disc's rim within the links' slab
    design = PARALLEL
    wide = upright_cylinder(radius=aperture_mm(design) / 2 + 2.0, height=60.0)
    box_too = trimesh.creation.box(extents=[aperture_mm(design) + 5.0] * 3)
    box_too.apply_translation([0, 0, box_too.extents[2] / 2])
    assert plan_grasps(design, wide, num_grasps=5) == []
    assert plan_grasps(design, box_too, num_grasps=5) == []


def test_bad_planner_arguments_raise_grasp_errors():
    with pytest.raises(GraspError, match="num_grasps"):
        plan_grasps(GripperDesign(), upright_cylinder(), num_grasps=-1)
    with pytest.raises(GraspError, match="trimesh"):
        plan_grasps(GripperDesign(), "not a mesh", num_grasps=1)
    open_mesh = upright_cylinder()
    open_mesh.update_faces(np.arange(len(open_mesh.faces) - 4))
    with pytest.raises(GraspError, match="watertight"):
        plan_grasps(GripperDesign(), open_mesh, num_grasps=1)


@pytest.mark.parametrize("mesh", [trimesh.creation.icosphere(3, 33.0),
                                  trimesh.creation.box(extents=[50.0, 60.0, 45.0])])
def test_planned_contacts_sit_on_the_surface_with_normals_pointing_into_the_object(mesh):
    mesh = mesh.copy()
    mesh.apply_translation([0.0, 0.0, -mesh.bounds[0, 2]])  # resting on the table
    grasps = plan_grasps(GripperDesign(), mesh, num_grasps=15, seed=2)
    assert len(grasps) == 15
    p = np.concatenate([g.contact_points_mm for g in grasps])
    n = np.concatenate([g.contact_normals for g in grasps])
    _, dist, _ = trimesh.proximity.closest_point(mesh, p)
    assert dist.max() < 0.5  # the contact patch's centre on a curved outline is a chord away
    # inward: 2 mm along the normal is inside the object, or on its surface where a link's corner
    # sits on the object's edge (the contact patch's centre is then on the edge itself)
    assert (trimesh.proximity.signed_distance(mesh, p + 2.0 * n) > -1e-6).all()
    assert not mesh.contains(p - 2.0 * n).any()


@pytest.mark.parametrize("name", object_names())
def test_every_library_object_gets_only_feasible_grasps(name):
    obj = get_object(name)
    design = GripperDesign()
    grasps = plan_grasps(design, obj, num_grasps=6, seed=0)
    model = ClosingModel.from_design(design)
    for g in grasps:
        assert set(g.contact_finger.tolist()) == {0, 1}  # both fingers hold it
        _, dist, _ = trimesh.proximity.closest_point(obj.mesh, g.contact_points_mm)
        assert dist.max() < 1.0
        corners = link_rectangles(model, g.q_history_rad).reshape(-1, 2)
        for y in (-design.link_width_mm / 2, design.link_width_mm / 2):
            local = np.stack([corners[:, 0], np.full(len(corners), y), corners[:, 1], np.ones(len(corners))])
            assert (g.object_T_gripper @ local)[2].min() >= -1e-6  # the fingers stay above the table
        assert g.quality.volume >= 0.0 and (g.quality.epsilon > 0) == g.quality.force_closure
    narrowest = min(s.min_width_mm for s in slice_mesh(obj.mesh, design.link_width_mm))
    if narrowest >= aperture_mm(design) - 2.0:
        assert grasps == []  # nothing fits between the open fingers


def test_slices_of_a_rotated_mesh_are_not_the_upright_meshes_slices():
    from studio.grasp import slicing

    upright = trimesh.creation.cylinder(radius=30.0, height=150.0, sections=48)
    upright.apply_translation((0.0, 0.0, 75.0))
    laid = upright.copy()
    laid.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1.0, 0.0, 0.0)))
    slicing.slice_mesh(upright)
    after_upright = slicing.slice_mesh(laid)
    slicing._slices_cached.cache_clear()
    fresh = slicing.slice_mesh(laid)
    assert len(after_upright) == len(fresh)
    for a, b in zip(after_upright, fresh, strict=True):
        np.testing.assert_allclose(a.to_3d, b.to_3d)


def test_rejected_candidates_are_counted_by_reason_and_do_not_change_the_grasps():
    from collections import Counter

    from studio.grasp.planner import REJECTION_REASONS

    design = GripperDesign(palm_width_mm=60.0, proximal_length_mm=75.0, distal_length_mm=45.0)
    mesh = upright_cylinder(radius=20.0, height=100.0)
    counts: Counter[str] = Counter()
    with_counts = plan_grasps(design, mesh, num_grasps=8, seed=1, rejections=counts)
    without = plan_grasps(design, mesh, num_grasps=8, seed=1)
    assert [g.object_T_gripper.tolist() for g in with_counts] == [g.object_T_gripper.tolist() for g in without]
    assert set(counts) <= set(REJECTION_REASONS)
    assert sum(counts.values()) > 0
    # long fingers on a narrow palm: some closings end with the fingers overlapping (paper Fig. 8b)
    assert counts["fingers collide"] > 0


def test_contact_normals_stay_unit_where_a_patch_has_no_direction_of_its_own():
    """Found by the optimiser: on this design the foam cylinder gave a contact patch whose outline
    normals cancel, and the normalised sum was 0/0 (NaN reached qhull). The face's normal is taken."""
    design = GripperDesign(knuckle_length_mm=34.4, proximal_length_mm=69.5, distal_length_mm=32.5)
    with np.errstate(invalid="raise", divide="raise"):
        grasps = plan_grasps(design, get_object("foam_cylinder"), num_grasps=42, seed=0)
    assert len(grasps) == 42
    n = np.concatenate([g.contact_normals for g in grasps])
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-9)


SPOOL_BAR_R, SPOOL_DISC_R, SPOOL_INNER, SPOOL_HALF = 25.0, 45.0, 35.0, 45.0


def standing_spool() -> trimesh.Trimesh:
    """A bar (Ø50 mm) between two discs (Ø90 mm, 10 mm thick), standing on one disc: only the bar
    fits between the fingers, from the side, and the palm is wider than the bar is long."""
    profile = [(0.0, -SPOOL_HALF), (SPOOL_DISC_R, -SPOOL_HALF), (SPOOL_DISC_R, -SPOOL_INNER),
               (SPOOL_BAR_R, -SPOOL_INNER), (SPOOL_BAR_R, SPOOL_INNER), (SPOOL_DISC_R, SPOOL_INNER),
               (SPOOL_DISC_R, SPOOL_HALF), (0.0, SPOOL_HALF)]
    mesh = trimesh.creation.revolve(profile, sections=96)
    mesh.apply_translation([0.0, 0.0, SPOOL_HALF])
    mesh.metadata["name"] = "spool"
    assert mesh.is_watertight
    return mesh


def _inside_spool(p: np.ndarray) -> np.ndarray:
    """Analytic inside test of `standing_spool` (object frame, mm), 0.5 mm deep."""
    axial, r = np.abs(p[:, 2] - SPOOL_HALF), np.hypot(p[:, 0], p[:, 1])
    radius = np.where(axial >= SPOOL_INNER, SPOOL_DISC_R, SPOOL_BAR_R)
    return (axial < SPOOL_HALF - 0.5) & (r < radius - 0.5)


def test_the_palm_and_knuckles_clear_the_object_beyond_the_fingers_slab():
    """The fingers close on the spool's bar, but the palm (87 mm along the joint axes) spans the
    discs: checked on the printed palm and knuckles (their surface, densely sampled) against the
    spool's analytic solid, not with the planner's own hulls and surface points. Short fingers,
    so that they can wrap the bar with the palm close."""
    from collections import Counter

    from cad.assembly import assemble
    from cad.part import build_part
    from studio.grasp.envelope import BODY_INSTANCES
    from studio.grasp.planner import REJECTION_REASONS

    design = GripperDesign(proximal_length_mm=45.0, distal_length_mm=25.0, proximal_open_stop_deg=0.0)
    counts: Counter[str] = Counter()
    grasps = plan_grasps(design, standing_spool(), num_grasps=20, seed=0, rejections=counts)
    assert len(grasps) == 20
    assert counts[REJECTION_REASONS[6]] > 0  # the case arises: grasps of the bar whose palm meets a disc
    poses = assemble(design, np.zeros((2, 2)))
    samples = {}
    for instance, part in BODY_INSTANCES:
        mesh = build_part(design, part, "draft").mesh.copy()
        mesh.apply_transform(poses[instance])
        samples[instance] = np.vstack([mesh.vertices, trimesh.sample.sample_surface_even(mesh, 20000, seed=1)[0]])
    for g in grasps:
        for instance, pts in samples.items():
            world = pts @ g.object_T_gripper[:3, :3].T + g.object_T_gripper[:3, 3]
            assert not _inside_spool(world).any(), (instance, g.palm_gap_mm)
