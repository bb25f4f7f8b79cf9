"""The household object library: every object's mesh, mass properties, collision pieces, rest in pybullet, CLI."""

from __future__ import annotations

import json
import math
import os
import tempfile

import numpy as np
import pybullet as p
import pytest
from scipy.spatial.transform import Rotation

from objects import shape
from objects.household import HouseholdObject, support_centre
from objects.library import (
    LIGHT_MASS_G,
    all_tags,
    get_object,
    get_spec,
    list_objects,
    object_names,
    objects_with_tag,
)
from studio.cli import main
from studio.errors import ObjectError

NAMES = object_names()
LYING = [n for n in NAMES if get_spec(n).long_axis is not None]


@pytest.fixture(params=NAMES)
def obj(request: pytest.FixtureRequest) -> HouseholdObject:
    return get_object(request.param)


# ------------------------------------------------------------------------------- registry


def test_library_lists_eighteen_objects_in_a_stable_order_with_unique_names():
    objs = list_objects()
    assert len(objs) == 18
    assert [o.name for o in objs] == NAMES == [o.name for o in list_objects()]
    assert len(set(NAMES)) == 18
    assert all(get_object(n) is o for n, o in zip(NAMES, objs, strict=True))


def test_library_holds_the_paper_light_objects_and_the_usual_shapes():
    bottle = get_object("pet_bottle_500ml_empty")
    assert 15.0 <= bottle.mass_g <= 25.0 and "bottle" in bottle.tags and "light" in bottle.tags
    assert 60.0 <= bottle.size_mm[0] <= 70.0 and 195.0 <= bottle.size_mm[2] <= 215.0
    for name in ("foam_brick", "plastic_cup", "tennis_ball"):
        assert "light" in get_object(name).tags
    assert len(objects_with_tag("can")) >= 4
    assert len(objects_with_tag("box")) >= 3
    assert len(objects_with_tag("sphere")) >= 3
    assert [o.name for o in objects_with_tag("handle")] == ["mug"]
    sources = [o.source for o in list_objects()]
    assert sum("Calli et al." in s for s in sources) >= 12
    assert all("Calli et al." in s or "engineering assumption" in s for s in sources)


def test_light_tag_marks_exactly_the_objects_up_to_the_light_mass():
    for o in list_objects():
        assert ("light" in o.tags) == (o.mass_g <= LIGHT_MASS_G), o.name


def test_unknown_object_name_lists_the_names_and_suggests_the_closest():
    with pytest.raises(ObjectError) as info:
        get_object("tenis_ball")
    message = str(info.value)
    assert "'tenis_ball'" in message and "Did you mean 'tennis_ball'" in message
    assert all(n in message for n in NAMES)


def test_tag_filter_returns_only_tagged_objects_and_rejects_an_unused_tag():
    cylinders = objects_with_tag("cylindrical")
    assert cylinders and all("cylindrical" in o.tags for o in cylinders)
    assert "cylindrical" in all_tags()
    with pytest.raises(ObjectError, match="tags in use: .*cylindrical"):
        objects_with_tag("squishy_octagon")


def test_to_dict_is_json_with_the_real_mass_and_size(obj):
    data = json.loads(json.dumps(obj.to_dict()))
    assert data["name"] == obj.name and data["mass_g"] == obj.mass_g
    assert data["size_mm"] == pytest.approx(list(obj.size_mm), abs=1e-3)
    assert np.allclose(data["inertia_kg_m2"], obj.inertia_kg_m2, rtol=1e-5, atol=1e-15)


# --------------------------------------------------------------------------------- meshes


def test_every_mesh_is_a_watertight_consistently_wound_solid(obj):
    m = obj.mesh
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    assert len(m.faces) <= 6000, "a modest facet count"


def test_every_mesh_volume_is_close_to_the_one_its_dimensions_imply(obj):
    spec = get_spec(obj.name)
    assert obj.volume_mm3 == pytest.approx(spec.reference_volume_mm3, rel=spec.volume_tolerance_ratio)


def test_a_revolved_can_is_the_smooth_volume_times_the_polygon_area_ratio():
    can = get_object("tomato_soup_can")
    r, h, c = 33.0, 101.0, 1.5
    profile = np.array([[0, 0], [r - c, 0], [r, c], [r, h - c], [r - c, h], [0, h]], dtype=float)
    exact = shape.profile_volume_mm3(profile) * shape.polygon_area_ratio(shape.DEFAULT_SEGMENTS)
    assert can.volume_mm3 == pytest.approx(exact, rel=1e-9)


def test_every_object_rests_with_its_origin_at_the_centre_of_its_base(obj):
    v = np.asarray(obj.mesh.vertices)
    assert v[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(support_centre(v), 0.0, atol=1e-6)


def test_every_centre_of_mass_lies_inside_the_object_bounds_and_on_its_axis(obj):
    com = obj.center_of_mass_mm
    lo, hi = obj.mesh.bounds
    assert np.all(com > lo) and np.all(com < hi)
    if "handle" not in obj.tags:  # every other object is symmetric about its vertical axis
        assert np.allclose(com[:2], 0.0, atol=1e-3)
    else:
        assert 0.0 < com[0] < 15.0  # the handle on +x pulls the mass that way, a little


def test_the_mug_is_one_body_with_a_hole_through_its_handle():
    mug = get_object("mug").mesh
    assert mug.body_count == 1
    assert mug.euler_number == 0  # genus 1: the handle is welded on, not a second body
    assert mug.extents[0] > 105.0  # body Ø80 plus the handle's reach


def _radius_at(mesh, z_mm: float) -> float:
    import trimesh

    lines = trimesh.intersections.mesh_plane(mesh, [0.0, 0.0, 1.0], [0.0, 0.0, z_mm])
    return float(np.hypot(lines[..., 0], lines[..., 1]).max())


def test_the_bottle_has_a_neck_narrower_than_its_body_and_cap():
    mesh = get_object("pet_bottle_500ml_empty").mesh
    body, neck, ring, cap = (_radius_at(mesh, z) for z in (60.0, 181.0, 176.0, 195.0))
    assert body == pytest.approx(32.5, abs=0.05)
    assert neck == pytest.approx(13.5, abs=0.05) and ring == pytest.approx(16.5, abs=0.05)
    assert cap == pytest.approx(15.0, abs=0.05)
    assert neck < cap < ring < body


def test_the_empty_bottle_displaces_a_bit_more_than_its_capacity():
    volume_ml = get_object("pet_bottle_500ml_empty").volume_mm3 / 1e3
    assert 500.0 < volume_ml < 600.0


# ------------------------------------------------------------------------ mass properties


def test_every_inertia_is_symmetric_positive_definite_and_physical(obj):
    inertia = obj.inertia_kg_m2
    assert np.allclose(inertia, inertia.T, atol=1e-15)
    moments, axes = obj.principal_inertia()
    assert np.all(moments > 0)
    assert moments[0] + moments[1] >= moments[2] * (1 - 1e-9)  # triangle inequality of a rigid body
    assert np.linalg.det(axes) == pytest.approx(1.0)
    assert np.allclose(axes @ np.diag(moments) @ axes.T, inertia, atol=1e-15)
    # no placeholder: within the bounds of the mass at its largest distance from the COM
    reach_m = np.linalg.norm(obj.mesh.vertices - obj.center_of_mass_mm, axis=1).max() * 1e-3
    assert moments[-1] < obj.mass_kg * reach_m**2


def test_a_solid_sphere_has_two_fifths_m_r_squared():
    ball = get_object("golf_ball")
    r = 42.7e-3 / 2
    assert np.diag(ball.inertia_kg_m2) == pytest.approx([0.4 * ball.mass_kg * r * r] * 3, rel=0.01)


def _thick_shell(mass_kg: float, r_out: float, r_in: float) -> float:
    return 0.4 * mass_kg * (r_out**5 - r_in**5) / (r_out**3 - r_in**3)


@pytest.mark.parametrize(("name", "diameter_mm", "wall_mm"),
                         [("ping_pong_ball", 40.0, 0.4), ("tennis_ball", 64.7, 3.5), ("apple", 75.0, 4.0)])
def test_a_hollow_sphere_matches_the_spherical_shell_formula(name, diameter_mm, wall_mm):
    ball = get_object(name)
    r = diameter_mm / 2e3
    expected = _thick_shell(ball.mass_kg, r, r - wall_mm / 1e3)
    assert np.diag(ball.inertia_kg_m2) == pytest.approx([expected] * 3, rel=0.01)


def test_a_ping_pong_ball_is_close_to_a_thin_shell_two_thirds_m_r_squared():
    ball = get_object("ping_pong_ball")
    r = 20e-3
    assert ball.inertia_kg_m2[2, 2] == pytest.approx(2 / 3 * ball.mass_kg * r * r, rel=0.03)


@pytest.mark.parametrize(("name", "diameter_mm", "height_mm"),
                         [("tomato_soup_can", 66.0, 101.0), ("chips_can", 75.0, 250.0), ("foam_cylinder", 60.0, 120.0)])
def test_a_solid_cylinder_matches_the_cylinder_formula(name, diameter_mm, height_mm):
    can = get_object(name)
    m, r, h = can.mass_kg, diameter_mm / 2e3, height_mm / 1e3
    lateral = m * (3 * r * r + h * h) / 12
    assert np.diag(can.inertia_kg_m2) == pytest.approx([lateral, lateral, 0.5 * m * r * r], rel=0.01)


def test_the_empty_bottle_spins_like_a_shell_not_like_a_solid():
    bottle = get_object("pet_bottle_500ml_empty")
    m, r = bottle.mass_kg, 32.5e-3
    solid = HouseholdObject(name="solid_bottle", description="", source="", mass_g=bottle.mass_g,
                            friction_ratio=0.3, tags=(), mesh=bottle.mesh)
    assert bottle.inertia_kg_m2[2, 2] > 0.75 * m * r * r  # a shell keeps its mass out at the wall
    assert solid.inertia_kg_m2[2, 2] < 0.5 * m * r * r
    assert bottle.center_of_mass_mm[2] == pytest.approx(solid.center_of_mass_mm[2], rel=0.25)


def test_a_wall_thicker_than_the_shape_allows_is_an_error_naming_the_object():
    ball = get_object("ping_pong_ball")
    bad = HouseholdObject(name="thick", description="", source="", mass_g=3.0, friction_ratio=0.3,
                          tags=(), mesh=ball.mesh, wall_mm=25.0)
    with pytest.raises(ObjectError, match="thick: wall_mm=25"):
        _ = bad.inertia_kg_m2


def test_a_non_positive_mass_is_rejected_with_its_value():
    ball = get_object("golf_ball")
    with pytest.raises(ObjectError, match="mass_g=-1"):
        HouseholdObject(name="x", description="", source="", mass_g=-1.0, friction_ratio=0.3, tags=(),
                        mesh=ball.mesh)


# ------------------------------------------------------------------------ collision pieces


def _inside_hull(points: np.ndarray, hull, tol: float) -> np.ndarray:
    normals, origins = hull.face_normals, hull.triangles[:, 0]
    offsets = np.einsum("ij,ij->i", normals, origins)
    return np.all(points @ normals.T - offsets <= tol, axis=1)


def test_collision_pieces_are_convex_and_cover_every_mesh_vertex(obj):
    pieces = obj.collision_pieces()
    assert pieces and all(pc.is_convex and pc.volume > 0 for pc in pieces)
    v = np.asarray(obj.mesh.vertices)
    covered = np.zeros(len(v), dtype=bool)
    for pc in pieces:
        covered |= _inside_hull(v, pc, tol=1e-6)
    assert covered.all()
    assert sum(pc.volume for pc in pieces) >= obj.volume_mm3 * (1 - 1e-6)


@pytest.mark.parametrize(("name", "point_mm"), [
    ("mug", (0.0, 0.0, 50.0)),  # inside the cup
    ("mug", (50.0, 0.0, 42.0)),  # in the handle's opening
    ("plastic_cup", (0.0, 0.0, 60.0)),
    ("pet_bottle_500ml_empty", (15.0, 0.0, 174.0)),  # the groove between shoulder and neck ring
])
def test_collision_pieces_of_a_concave_object_leave_its_hollows_free(name, point_mm):
    obj = get_object(name)
    assert not obj.mesh.contains([point_mm])[0]
    assert obj.mesh.convex_hull.contains([point_mm])[0]  # a single hull would fill it
    for pc in obj.collision_pieces():
        assert not _inside_hull(np.array([point_mm]), pc, tol=0.0)[0]


def test_collision_obj_text_holds_one_object_per_piece(obj):
    text = obj.collision_obj()
    assert text.count("\no piece_") == len(obj.collision_pieces())
    assert text.count("\nv ") == sum(len(pc.vertices) for pc in obj.collision_pieces())


# ----------------------------------------------------------------------------------- poses


@pytest.mark.parametrize("name", LYING)
def test_laid_on_side_puts_the_long_axis_along_y_resting_on_its_new_base(name):
    up = get_object(name)
    side = up.laid_on_side()
    assert side.pose == "on_side" and side.long_axis == (0.0, 1.0, 0.0)
    assert side.size_mm[1] == pytest.approx(up.size_mm[2], abs=1e-6)
    v = np.asarray(side.mesh.vertices)
    assert v[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(support_centre(v), 0.0, atol=1e-6)
    R = side.resting_poses()[0].pose_T_object  # identity in its own frame
    assert np.allclose(R, np.eye(4))
    T = up.resting_poses()[1].pose_T_object
    assert np.allclose(side.inertia_kg_m2, T[:3, :3] @ up.inertia_kg_m2 @ T[:3, :3].T, atol=1e-12)
    assert side.volume_mm3 == pytest.approx(up.volume_mm3, rel=1e-9)
    assert side.mass_g == up.mass_g


def test_a_ball_cannot_be_laid_on_its_side_and_says_so():
    with pytest.raises(ObjectError, match="golf_ball has no long axis"):
        get_object("golf_ball").laid_on_side()
    assert [pose.name for pose in get_object("golf_ball").resting_poses()] == ["upright"]


# ---------------------------------------------------------------------------------- pybullet


def _rest_on_plane(obj: HouseholdObject, seconds: float = 1.0, plane: str = "true_plane") -> tuple[float, float, float]:
    """(horizontal drift mm, rotation deg, height change mm) after `seconds` on a plane at 240 Hz."""
    cid = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setTimeStep(1 / 240, physicsClientId=cid)
        if plane == "true_plane":
            p.createMultiBody(0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid), physicsClientId=cid)
        else:
            import pybullet_data

            p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
            p.loadURDF("plane.urdf", physicsClientId=cid)
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, f"{obj.name}.obj")
            with open(path, "w") as fh:
                fh.write(obj.collision_obj())
            shape_id = p.createCollisionShape(p.GEOM_MESH, fileName=path, meshScale=[1e-3] * 3, physicsClientId=cid)
        assert shape_id >= 0
        moments, axes = obj.principal_inertia()
        body = p.createMultiBody(obj.mass_kg, shape_id, basePosition=[0, 0, 0],
                                 baseInertialFramePosition=obj.center_of_mass_m.tolist(),
                                 baseInertialFrameOrientation=Rotation.from_matrix(axes).as_quat().tolist(),
                                 physicsClientId=cid)
        assert len(p.getCollisionShapeData(body, -1, physicsClientId=cid)) == len(obj.collision_pieces())
        p.changeDynamics(body, -1, localInertiaDiagonal=moments.tolist(), lateralFriction=obj.friction_ratio,
                         physicsClientId=cid)
        assert p.getDynamicsInfo(body, -1, physicsClientId=cid)[0] == pytest.approx(obj.mass_kg)
        pos0, orn0 = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        for _ in range(int(seconds * 240)):
            p.stepSimulation(physicsClientId=cid)
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
    finally:
        p.disconnect(cid)
    turn = (Rotation.from_quat(orn) * Rotation.from_quat(orn0).inv()).magnitude()
    d = (np.asarray(pos) - np.asarray(pos0)) * 1e3
    return float(np.hypot(d[0], d[1])), math.degrees(turn), float(d[2])


def test_every_object_loads_in_pybullet_and_rests_still_on_a_plane_for_one_second(obj):
    drift_mm, turn_deg, dz_mm = _rest_on_plane(obj)
    assert drift_mm < 0.5 and turn_deg < 0.5
    assert abs(dz_mm) < 2.0  # pybullet's ~1 mm collision margin lifts it a little


@pytest.mark.parametrize("name", LYING)
@pytest.mark.parametrize("plane", ["true_plane", "plane_urdf"])
def test_objects_laid_on_their_side_do_not_roll_away(name, plane):
    drift_mm, turn_deg, dz_mm = _rest_on_plane(get_object(name).laid_on_side(), plane=plane)
    assert drift_mm < 0.5 and turn_deg < 0.5 and abs(dz_mm) < 2.0


# --------------------------------------------------------------------------------------- CLI


def test_cli_objects_list_json_gives_every_object_with_size_mass_tags_and_source(capsys):
    assert main(["objects", "list", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["name"] for d in data] == NAMES
    assert all({"size_mm", "mass_g", "tags", "source"} <= set(d) for d in data)


def test_cli_objects_list_filters_by_tag_and_prints_a_table(capsys):
    assert main(["objects", "list", "--tag", "light"]) == 0
    out = capsys.readouterr().out
    assert "pet_bottle_500ml_empty" in out and "20.0 g" in out and "source:" in out
    assert "master_chef_can" not in out


def test_cli_objects_show_json_is_the_object_dict(capsys):
    assert main(["objects", "show", "mug", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(json.dumps(get_object("mug").to_dict()))


def test_cli_objects_show_human_names_mass_and_source(capsys):
    assert main(["objects", "show", "tennis_ball"]) == 0
    out = capsys.readouterr().out
    assert "58 g (shell 3.5 mm)" in out and "Calli et al." in out


def test_cli_unknown_object_exits_2_with_the_list_of_names(capsys):
    assert main(["objects", "show", "teapot"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: unknown object 'teapot'") and "pet_bottle_500ml_empty" in err
    assert err.count("\n") == 1


def test_objects_survive_pickling_for_the_process_pool():
    import pickle

    mug = get_object("mug")
    copy = pickle.loads(pickle.dumps(mug))
    assert copy.name == mug.name and copy.mesh.is_watertight
    assert np.array_equal(copy.inertia_kg_m2, mug.inertia_kg_m2)
    assert len(copy.collision_pieces()) == len(mug.collision_pieces())


def test_the_package_re_exports_the_registry_and_the_importer():
    import objects

    assert objects.get_object is get_object and objects.list_objects is list_objects
    assert callable(objects.import_mesh) and objects.HouseholdObject is HouseholdObject


def test_an_object_is_laid_on_its_side_once():
    """The lying copy is made once per object, so a lying pool's trials find the simulation's hulls cached."""
    bottle = get_object("pet_bottle_500ml_empty")
    assert bottle.laid_on_side() is bottle.laid_on_side()
    assert bottle.laid_on_side().pose == "on_side" and bottle.pose == "upright"
