"""Session: the headless studio API (no viser): edits, history, saving, preview, geometry, exports."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
import trimesh

from studio.design import GripperDesign, design_from_mapping
from studio.errors import DesignError, JobCancelledError, StudioError
from studio.session import AUTOSAVE_NAME, DesignStore, Session, format_outcome, trajectory_series


@pytest.fixture()
def store(tmp_path):
    return DesignStore(tmp_path / "designs")


@pytest.fixture()
def session(store):
    return Session(store=store)


def test_a_refused_change_names_the_field_and_keeps_the_previous_design(session):
    session.set_field("proximal_length_mm", 60.0)
    with pytest.raises(DesignError) as err:
        session.set_field("proximal_length_mm", 500.0)
    assert err.value.field == "proximal_length_mm"
    assert "45" in str(err.value) and "75" in str(err.value)
    assert session.design.proximal_length_mm == 60.0


def test_a_change_that_breaks_a_cross_field_rule_is_refused_whole(session):
    with pytest.raises(DesignError) as err:
        session.apply(palm_width_mm=30.0, link_width_mm=25.0)
    assert err.value.field == "palm_width_mm"
    assert session.design == GripperDesign()


def test_an_unknown_field_is_refused_with_a_did_you_mean(session):
    with pytest.raises(DesignError, match="proximal_length_mm"):
        session.set_field("proximal_lenght_mm", 60.0)


def test_undo_and_redo_walk_the_history_and_a_new_edit_clears_redo(session):
    session.set_field("proximal_length_mm", 60.0)
    session.set_field("distal_length_mm", 30.0)
    change = session.undo()
    assert change is not None and change.fields == ("distal_length_mm",)
    assert session.design.distal_length_mm == GripperDesign().distal_length_mm
    session.redo()
    assert session.design.distal_length_mm == 30.0
    session.undo()
    session.set_field("knuckle_length_mm", 30.0)
    assert not session.can_redo
    assert session.redo() is None


def test_edits_with_the_same_merge_key_make_one_undo_step(session):
    for v in (50.0, 55.0, 60.0, 65.0):
        session.set_field("proximal_length_mm", v, merge_key="proximal_length_mm")
    session.undo()
    assert session.design.proximal_length_mm == GripperDesign().proximal_length_mm
    assert not session.can_undo


def test_a_change_to_the_same_value_is_not_an_undo_step(session):
    change = session.set_field("proximal_length_mm", GripperDesign().proximal_length_mm)
    assert change.fields == ()
    assert not session.can_undo


def test_autosave_brings_the_last_design_back_in_a_new_session(store):
    Session(store=store).set_field("distal_length_mm", 33.0)
    assert Session(store=store).design.distal_length_mm == 33.0


def test_without_autosave_the_design_is_written_only_when_asked(store):
    s = Session(store=store, autosave=False)
    s.set_field("distal_length_mm", 33.0)
    assert Session(store=store).design == GripperDesign()
    assert s.autosave_now()
    assert not s.autosave_now()
    assert Session(store=store).design.distal_length_mm == 33.0


def test_the_default_designs_folder_follows_the_environment_variable(tmp_path, monkeypatch):
    monkeypatch.setenv("GRIPPER_STUDIO_DESIGNS_DIR", str(tmp_path / "elsewhere"))
    Session().set_field("knuckle_length_mm", 30.0)
    assert (tmp_path / "elsewhere" / f"{AUTOSAVE_NAME}.toml").exists()


def test_a_corrupt_autosave_leaves_the_default_design_and_a_notice(store):
    store.directory.mkdir(parents=True)
    (store.directory / f"{AUTOSAVE_NAME}.toml").write_text("proximal_length_mm = 'long'\n")
    s = Session(store=store)
    assert s.design == GripperDesign()
    assert s.notices and "proximal_length_mm" in s.notices[0]


def test_designs_saved_by_name_load_back_and_the_autosave_is_not_listed(session):
    session.set_field("proximal_length_mm", 70.0)
    session.save_as("long fingers")
    session.reset()
    assert session.saved_names() == ["long fingers"]
    session.load_named("long fingers")
    assert session.design.proximal_length_mm == 70.0


def test_loading_an_unknown_name_lists_the_saved_designs(session):
    session.save_as("alpha")
    with pytest.raises(DesignError, match="alpha"):
        session.load_named("beta")


@pytest.mark.parametrize("bad", ["", "../escape", "a/b", ".hidden", "x" * 65])
def test_design_names_that_could_escape_the_folder_are_refused(session, bad):
    with pytest.raises(DesignError, match="not allowed"):
        session.save_as(bad)


def test_a_design_file_loads_from_text_and_bad_text_is_refused(session):
    text = session.export_design().decode().replace("58.4", "62.0")
    session.load_design_text(text)
    assert session.design.proximal_length_mm == 62.0
    with pytest.raises(DesignError, match="not valid TOML"):
        session.load_design_text("proximal_length_mm = = 3")
    assert session.design.proximal_length_mm == 62.0


def test_the_design_export_round_trips(session):
    import tomllib

    session.set_field("mechanism", "coupled")
    data = tomllib.loads(session.export_design().decode())
    assert design_from_mapping(data) == session.design


def test_preview_at_zero_is_open_and_at_one_is_the_end_of_the_free_closing(session):
    q0, carriage0, _ = session.preview_state(0.0)
    q1, carriage1, spool1 = session.preview_state(1.0)
    assert np.allclose(q0, 0.0) and np.allclose(carriage0, 0.0)
    assert np.allclose(q1, session.closing().final_q_rad)
    assert carriage1[0] > 0 and spool1[0] == pytest.approx(carriage1[0] / session.design.spool_radius_mm)


def test_preview_closes_both_links_together_under_the_movable_pulley(session):
    q, _, _ = session.preview_state(0.3)
    assert q[0, 0] > 0 and q[0, 1] > 0
    assert np.allclose(q[0], q[1])


def test_a_preview_fraction_out_of_range_is_refused(session):
    with pytest.raises(StudioError, match="0 to 1"):
        session.preview_poses(1.5)


def test_preview_poses_cover_every_instance(session):
    poses = session.preview_poses(0.5)
    assert set(poses) == set(session.instances)
    for T in poses.values():
        assert T.shape == (4, 4) and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3))


def test_a_one_slider_change_rebuilds_only_the_parts_that_field_touches(session):
    a = session.parts("draft")
    session.set_field("distal_length_mm", 30.0)
    b = session.parts("draft")
    assert b["distal"] is not a["distal"]
    assert b["palm"] is a["palm"] and b["proximal"] is a["proximal"]
    with pytest.raises(StudioError, match="draft, print"):
        session.parts("fine")


def test_a_longer_proximal_link_gives_a_longer_proximal_part(session):
    before = session.parts()["proximal"].extents.max()
    session.set_field("proximal_length_mm", 70.0)
    assert session.parts()["proximal"].extents.max() == pytest.approx(before + 70.0 - 58.4, abs=0.5)


def test_the_stl_zip_holds_one_watertight_stl_per_part(session):
    with zipfile.ZipFile(io.BytesIO(session.export_stl_zip())) as zf:
        names = zf.namelist()
        assert {n[:-4] for n in names} == set(session.parts())
        for n in names:
            mesh = trimesh.load(io.BytesIO(zf.read(n)), file_type="stl")
            assert mesh.is_watertight and mesh.volume > 0


def test_the_readout_shows_the_pulley_ratio_and_the_pla_mass(session):
    session.set_field("distal_pulley_radius_mm", 6.5)
    text = session.readout_text()
    assert f"{8.1 / 6.5:.3f}" in text
    assert "PLA mass" in text


def test_the_session_lists_the_same_trials_as_the_simulator():
    from studio.session import TRIALS
    from studio.sim.trial import TRIALS as SIM_TRIALS

    assert tuple(SIM_TRIALS) == TRIALS


def test_a_new_session_starts_on_the_empty_pet_bottle_and_lays_it_out_under_the_fingers(session):
    layout = session.layout()
    assert layout.object_name == "pet_bottle_500ml_empty"
    assert layout.world_T_gripper[2, 2] == pytest.approx(-1.0)  # fingers point down
    assert layout.world_T_object[2, 3] >= 0.0
    palm_z = layout.world_T_gripper[2, 3]
    assert palm_z > layout.object_mesh.bounds[1][2] - layout.object_mesh.bounds[0][2]


def test_an_unknown_object_is_refused_with_the_list_of_names(session):
    with pytest.raises(StudioError, match="tennis_ball"):
        session.select_object("tenis_ball")
    assert session.object_name == "pet_bottle_500ml_empty"


def test_simulating_without_an_object_says_to_choose_one(session):
    session.select_object(None)
    with pytest.raises(StudioError, match="choose an object"):
        session.simulate("close")


def test_a_close_trial_becomes_a_replay_with_a_mesh_and_a_pose_per_frame_for_every_body(session):
    traj = session.simulate("close", progress=lambda f: None)
    replay = session.replay
    assert session.last_trajectory is traj
    assert set(replay.keys) == set(traj.body_names)
    T = len(traj.t_s)
    assert replay.positions_mm.shape == (T, len(replay.keys), 3) and replay.wxyz.shape == (T, len(replay.keys), 4)
    b = traj.body_names.index("object")
    assert np.allclose(replay.positions_mm[:, replay.keys.index("object")], traj.positions_m[:, b] * 1000)
    series = trajectory_series(traj)
    assert all(values.shape[0] == T for _, values in series.values())
    assert traj.outcome in format_outcome(traj)


def test_a_cancelled_simulation_raises_and_keeps_no_replay(session):
    with pytest.raises(JobCancelledError):
        session.simulate("close", cancel=lambda: True)
    assert session.replay is None


def test_an_uploaded_mesh_is_imported_in_mm_and_selected(session):
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.03)  # metres: the auto rule says m
    messages = session.upload_object("ball.stl", ball.export(file_type="stl"))
    assert session.object_name == "ball" and "ball" in session.object_names()
    assert max(session.current_object.size_mm) == pytest.approx(60.0, rel=0.02)
    assert any("m" in m for m in messages)


def test_an_upload_over_the_size_limit_is_refused_before_import(session, monkeypatch):
    monkeypatch.setattr("studio.session.scene.MAX_UPLOAD_BYTES", 1000)
    with pytest.raises(StudioError, match="over the upload limit"):
        session.upload_object("big.stl", b"x" * 2000)


def test_an_unreadable_upload_is_an_object_error_naming_the_file(session):
    with pytest.raises(StudioError, match="junk.stl"):
        session.upload_object("junk.stl", b"not a mesh at all")
    assert session.object_name == "pet_bottle_500ml_empty"


def test_the_printability_readout_comes_from_the_cad_checks(session):
    p = session.printability()
    assert {r["part"] for r in p["parts"]} == set(session.parts())
    assert p["total_mass_g"] > 0 and p["fits_bed"]
    session.apply(bed_x_mm=100.0, bed_y_mm=100.0, bed_z_mm=100.0)
    assert not session.printability()["fits_bed"]


@pytest.mark.parametrize("export", ["export_3mf", "export_urdf_zip"])
def test_the_3mf_and_urdf_exports_are_non_empty_files(session, export):
    data = getattr(session, export)()
    if export == "export_3mf":
        name, data = data
        assert name == "gripper_plate.3mf"
    assert len(data) > 1000
    if export == "export_urdf_zip":
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            assert "gripper_urdf/gripper.urdf" in zf.namelist()


def test_planned_grasps_form_a_pool_whose_q_sums_the_force_closed_volumes(session):
    session.select_object("tennis_ball")
    pool = session.plan_grasps(6)
    assert len(pool) > 0
    assert pool.total_quality() == pytest.approx(float(pool.volume[pool.force_closure].sum()))
    view = session.grasp_view(0)
    assert view.object_name == "tennis_ball" and set(view.poses) == set(session.instances)
    assert len(view.contact_points_mm) == int(pool.num_contacts[0])
    with pytest.raises(StudioError, match="does not exist"):
        session.grasp_view(len(pool))


def test_the_grasp_readout_gives_the_grasp_the_pool_q_and_a_row_per_object(session):
    from studio.session import format_grasp

    session.select_object("pet_bottle_500ml_empty")
    pool = session.plan_grasps(4)
    text = format_grasp(session.grasp_view(0), pool)
    assert f"**Grasp 1 of {len(pool)}** on pet_bottle_500ml_empty" in text
    assert f"**{pool.total_quality():.4g}**" in text
    rows = [line for line in text.splitlines() if line.startswith("| pet bottle 500ml empty |")]
    assert len(rows) == 1 and rows[0].split("|")[2].strip() == str(len(pool))


def test_the_library_pool_covers_every_library_object(session):
    from objects.library import object_names

    pool = session.plan_grasps(1, library=True)
    assert list(pool.object_names) == object_names()


def test_the_optimum_of_an_annealing_run_is_applied_as_one_undo_step(session):
    session.select_object("tennis_ball")
    with pytest.raises(StudioError, match="optimiser first"):
        session.use_optimum()
    result = session.optimise(2, per_object=3)
    assert len(result.history) == 3
    session.use_optimum()
    assert session.design == result.best_design
    session.undo()
    assert session.design == GripperDesign()


def test_a_new_drag_of_the_same_slider_after_a_release_is_its_own_undo_step(session):
    session.set_field("proximal_length_mm", 60.0, merge_key="proximal_length_mm")
    session.end_merge()
    session.set_field("proximal_length_mm", 70.0, merge_key="proximal_length_mm")
    session.undo()
    assert session.design.proximal_length_mm == 60.0


#: The arm bodies a pick_place Trajectory carries (studio.sim.pick_place: "arm_" + the xArm6 link names).
ARM_BODIES = ["arm_link_base", *(f"arm_link{i}" for i in range(1, 7))]


def _arm_trajectory(num_frames: int = 3):
    """A tiny stand-in Trajectory: the object and the arm's links, at the URDF's zero pose per frame."""
    from types import SimpleNamespace

    names = ["object", *ARM_BODIES]
    pos = np.zeros((num_frames, len(names), 3))
    pos[:, :, 2] = np.linspace(0.0, 0.6, len(names))
    pos[:, :, 0] += np.linspace(0.0, 0.1, num_frames)[:, None]  # the bodies move along x
    wxyz = np.tile([1.0, 0.0, 0.0, 0.0], (num_frames, len(names), 1))
    return SimpleNamespace(t_s=np.linspace(0.0, 0.2, num_frames), body_names=names, positions_m=pos, wxyz=wxyz)


def test_the_pick_place_arm_has_a_mesh_for_every_link_and_is_drawn_in_the_replay():
    from studio.session import _build_replay, _Run

    meshes = Session.arm_meshes()
    assert set(ARM_BODIES) <= set(meshes)
    assert all(len(meshes[n].faces) > 0 for n in ARM_BODIES)
    extent_m = trimesh.util.concatenate([meshes[n] for n in ARM_BODIES]).extents.max() / 1000.0
    assert 0.1 < extent_m < 2.0  # mm in the Session; the xArm6's links are metres in the URDF
    traj = _arm_trajectory()
    replay = _build_replay([_Run("pick_place", GripperDesign(), trimesh.creation.box((50, 50, 50)), traj,
                                 np.zeros(3))])
    assert replay.skipped == ()
    assert set(ARM_BODIES) <= set(replay.keys)
    assert all(replay.parts[n] == "arm" and len(replay.meshes[n].faces) for n in ARM_BODIES)
    b = replay.keys.index("arm_link3")
    assert np.allclose(replay.positions_mm[:, b], traj.positions_m[:, traj.body_names.index("arm_link3")] * 1000)
