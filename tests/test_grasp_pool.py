"""The grasp pool: packing, summary, Q, save/load round trip, and `studio plan`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from studio.cli import main
from studio.design import GripperDesign
from studio.errors import GraspError
from studio.grasp.pool import GraspPool, build_pool
from studio.grasp.quality import pool_quality


def cylinder(name: str, radius: float, height: float) -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=64)
    mesh.apply_translation([0.0, 0.0, height / 2])
    mesh.metadata["name"] = name
    return mesh


@pytest.fixture(scope="module")
def pool() -> GraspPool:
    objects = [cylinder("can", 30.0, 110.0), cylinder("puck", 22.0, 40.0)]
    return build_pool(GripperDesign(), objects, per_object=12, seed=3)


def test_pool_packs_every_grasp_with_padded_contacts(pool):
    assert pool.object_names == ("can", "puck")
    assert len(pool) == int(sum(r.num_grasps for r in pool.summary()))
    assert pool.contact_points_mm.shape == (len(pool), 4, 3)
    for i in range(len(pool)):
        k = pool.num_contacts[i]
        assert 2 <= k <= 4
        assert np.all(pool.contact_finger[i, :k] >= 0) and np.all(pool.contact_finger[i, k:] == -1)
        assert set(pool.contact_finger[i, :k]) == {0, 1}  # a grasp touches with both fingers
        assert np.all(pool.contact_points_mm[i, k:] == 0)
    assert pool.q_history_rad.shape[:1] == (len(pool),) and pool.free_mask.shape == pool.q_history_rad.shape[:3]


def test_total_quality_is_the_sum_of_force_closed_volumes_and_of_the_per_object_q(pool):
    assert pool.total_quality() == pytest.approx(float(pool.volume[pool.force_closure].sum()))
    assert pool.total_quality() == pytest.approx(sum(r.quality for r in pool.summary()))
    for i, row in enumerate(pool.summary()):
        sel = pool.object_index == i
        assert row.num_grasps == sel.sum()
        assert row.force_closed_ratio == pytest.approx(pool.force_closure[sel].mean())
        assert row.volume_max == pytest.approx(pool.volume[sel].max())


def test_non_force_closed_grasps_have_zero_epsilon(pool):
    assert np.all(pool.epsilon[~pool.force_closure] == 0.0)
    assert np.all(pool.epsilon[pool.force_closure] > 0.0)


def test_pool_file_round_trip_keeps_every_array(pool, tmp_path):
    path = pool.save(tmp_path / "sub" / "pool.npz")
    back = GraspPool.load(path)
    assert back.object_names == pool.object_names
    assert back.metadata == pool.metadata and back.metadata["seed"] == 3
    for name in ("object_index", "object_T_gripper", "contact_points_mm", "contact_finger", "volume", "epsilon",
                 "force_closure", "q_history_rad", "free_mask"):
        np.testing.assert_array_equal(getattr(back, name), getattr(pool, name))
    assert back.total_quality() == pool.total_quality()
    assert [p.name for p in tmp_path.joinpath("sub").iterdir()] == ["pool.npz"]  # no temporary left


def test_loading_something_that_is_not_a_pool_names_the_file(tmp_path):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(GraspError, match="x.npz"):
        GraspPool.load(bad)
    with pytest.raises(GraspError, match="does not exist"):
        GraspPool.load(tmp_path / "missing.npz")


def test_free_motion_samples_are_the_masked_history_and_follow_the_springs_ratio(pool):
    every = pool.free_motion_q_rad(exclude_stops=False)
    assert every.shape == (int(pool.free_mask.sum()), 2)
    q = pool.free_motion_q_rad()
    limits = np.radians([90.0, 90.0])
    assert 0 < len(q) <= len(every) and np.all(q < limits)
    # movable pulley in free closing: dq2/dq1 = (r2 k1) / (r1 k2) once both joints have left their preloads
    d = GripperDesign()
    moving = q[(q[:, 0] > 1e-6) & (q[:, 1] > 1e-6)]
    slope = np.polyfit(moving[:, 0], moving[:, 1], 1)[0]
    assert slope == pytest.approx(d.distal_pulley_radius_mm * d.proximal_spring_nmm_per_rad
                                  / (d.proximal_pulley_radius_mm * d.distal_spring_nmm_per_rad), rel=1e-3)


def test_a_pool_refuses_two_objects_with_the_same_name():
    with pytest.raises(GraspError, match="unique"):
        build_pool(GripperDesign(), [cylinder("can", 30.0, 80.0), cylinder("can", 25.0, 60.0)], per_object=1)


def test_pool_quality_of_an_empty_pool_is_zero():
    empty = GraspPool.from_grasps([], ["nothing"])
    assert len(empty) == 0 and empty.total_quality() == 0.0
    assert empty.summary()[0].num_grasps == 0
    assert pool_quality(np.zeros(0), np.zeros(0, dtype=bool)) == 0.0


def test_studio_plan_prints_a_json_summary_and_saves_a_pool_that_loads(tmp_path, capsys):
    out = tmp_path / "pool.npz"
    code = main(["plan", "--objects", "tennis_ball,foam_brick", "--per-object", "4", "--seed", "2",
                 "--out", str(out), "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in data["objects"]] == ["tennis_ball", "foam_brick"]
    assert data["num_grasps"] == sum(r["num_grasps"] for r in data["objects"]) > 0
    loaded = GraspPool.load(out)
    assert len(loaded) == data["num_grasps"]
    assert loaded.total_quality() == pytest.approx(data["total_quality"])


def test_studio_plan_human_output_has_one_row_per_object(capsys):
    assert main(["plan", "--objects", "tennis_ball", "--per-object", "3", "--set", "distal_length_mm=40"]) == 0
    text = capsys.readouterr().out
    assert "tennis_ball" in text and "Q =" in text


def test_studio_plan_lists_the_grasps_that_touch_with_all_four_links(tmp_path, capsys):
    """The pool index of each four-link grasp, as `studio simulate --grasp POOL.npz:K` takes it."""
    wrap = ["--design", str(Path(__file__).resolve().parents[1] / "examples" / "wrap_lying_bottle.toml")]
    argv = ["plan", *wrap, "--objects", "pet_bottle_500ml_empty", "--lying", "--per-object", "6", "--seed", "2"]
    out = tmp_path / "wrap.npz"
    assert main([*argv, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    pool = GraspPool.load(out)
    four = [int(k) for k in np.flatnonzero(pool.num_contacts == 4)]
    assert four and f"touching with all four links: {', '.join(map(str, four))} " in text
    assert f"studio simulate --grasp {out}:K" in text
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["four_link_grasps"] == four


@pytest.mark.parametrize("argv", [["plan", "--objects", "no_such_thing"], ["plan", "--per-object", "0"],
                                  ["plan", "--set", "proximal_length_mm=999"]])
def test_studio_plan_exits_2_with_one_line_on_bad_input(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and err.count("\n") == 1
