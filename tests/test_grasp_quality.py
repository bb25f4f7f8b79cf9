"""Wrench-space quality on textbook contact sets with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from studio.grasp.quality import (
    contact_wrenches,
    evaluate_grasp,
    evaluate_grasps,
    evaluate_padded,
    pool_quality,
)

BOX_HALF = np.array([30.0, 20.0, 50.0])
MAX_RADIUS = float(np.linalg.norm(BOX_HALF))


def box_four_contacts() -> tuple[np.ndarray, np.ndarray]:
    """Two contacts on each of the box's ±x faces, at different heights (an enveloping pinch)."""
    a, _, c = BOX_HALF
    pts = np.array([[-a, 0.0, 0.6 * c], [-a, 5.0, -0.6 * c], [a, -5.0, 0.6 * c], [a, 0.0, -0.6 * c]])
    nrm = np.array([[1.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0], [-1.0, 0, 0]])
    return pts, nrm


def test_each_contact_gives_eight_unit_normal_edges_within_the_friction_cone():
    pts, nrm = box_four_contacts()
    w = contact_wrenches(pts, nrm, 0.5, np.zeros(3), MAX_RADIUS)
    assert w.shape == (32, 6)
    f = w[:, :3].reshape(4, 8, 3)
    normal_part = np.einsum("cej,cj->ce", f, nrm)
    np.testing.assert_allclose(normal_part, 1.0)
    tangential = np.linalg.norm(f - normal_part[..., None] * nrm[:, None, :], axis=2)
    np.testing.assert_allclose(tangential, 0.5)
    # torques are scaled by 1/max_radius so that |tau| <= |f|
    assert np.all(np.linalg.norm(w[:, 3:], axis=1) <= np.linalg.norm(w[:, :3], axis=1) + 1e-12)


def test_antipodal_pair_with_friction_is_not_six_dimensional_and_has_zero_volume():
    pts = np.array([[-30.0, 0, 0], [30.0, 0, 0]])
    nrm = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    q = evaluate_grasp(pts, nrm, 0.8, np.zeros(3), MAX_RADIUS)
    assert q.volume == 0.0 and q.epsilon == 0.0 and not q.force_closure
    assert q.rank == 5
    assert "5 of the 6" in q.reason


def test_four_contacts_around_a_box_are_force_closure_with_positive_volume_and_epsilon():
    pts, nrm = box_four_contacts()
    q = evaluate_grasp(pts, nrm, 0.5, np.zeros(3), MAX_RADIUS)
    assert q.force_closure, q.reason
    assert q.volume > 1e-6 and q.epsilon > 1e-4
    assert q.reason == "force closure"


def test_four_contacts_on_two_adjacent_faces_span_six_dimensions_but_are_not_force_closure():
    a, _, c = BOX_HALF
    pts = np.array([[-a, 0.0, 0.6 * c], [-a, 5.0, -0.6 * c], [-10.0, -5.0, c], [15.0, 8.0, c]])
    nrm = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 0, -1.0], [0, 0, -1.0]])
    q = evaluate_grasp(pts, nrm, 0.5, np.zeros(3), MAX_RADIUS)
    assert q.rank == 6
    assert not q.force_closure and q.epsilon == 0.0
    assert q.volume > 0.0  # a full-dimensional hull that misses the origin (nothing pushes along -x)


def test_contacts_with_one_shared_normal_are_flat_in_the_normal_force():
    a, _, c = BOX_HALF
    pts = np.array([[-a, 0.0, 0.6 * c], [-a, 5.0, -0.6 * c], [-a, -5.0, 0.2 * c], [-a, 8.0, -0.1 * c]])
    q = evaluate_grasp(pts, np.tile([1.0, 0, 0], (4, 1)), 0.5, np.zeros(3), MAX_RADIUS)
    assert q.rank == 5 and q.volume == 0.0 and "5 of 6" in q.reason


def test_volume_agrees_with_qhull_default_options():
    pts, nrm = box_four_contacts()
    w = contact_wrenches(pts, nrm, 0.5, np.zeros(3), MAX_RADIUS)
    exact = ConvexHull(w).volume
    assert evaluate_grasp(pts, nrm, 0.5, np.zeros(3), MAX_RADIUS).volume == pytest.approx(exact, rel=1e-7)


def test_quality_does_not_depend_on_contact_order():
    pts, nrm = box_four_contacts()
    base = evaluate_grasp(pts, nrm, 0.5, np.zeros(3), MAX_RADIUS)
    for perm in ([3, 2, 1, 0], [1, 3, 0, 2]):
        q = evaluate_grasp(pts[perm], nrm[perm], 0.5, np.zeros(3), MAX_RADIUS)
        assert q.volume == pytest.approx(base.volume, rel=1e-7)
        assert q.epsilon == pytest.approx(base.epsilon, rel=1e-6)


def test_quality_is_invariant_to_a_rigid_motion_of_the_whole_grasp():
    pts, nrm = box_four_contacts()
    centre = np.array([1.0, -2.0, 3.0])
    base = evaluate_grasp(pts, nrm, 0.6, centre, MAX_RADIUS)
    rot = Rotation.from_euler("xyz", [0.3, -1.1, 2.0])
    shift = np.array([120.0, -40.0, 7.5])
    q = evaluate_grasp(rot.apply(pts) + shift, rot.apply(nrm), 0.6, rot.apply(centre) + shift, MAX_RADIUS)
    assert q.volume == pytest.approx(base.volume, rel=1e-7)
    assert q.epsilon == pytest.approx(base.epsilon, rel=1e-6)
    assert q.force_closure == base.force_closure


def test_larger_friction_never_shrinks_the_hull():
    pts, nrm = box_four_contacts()
    vols = [evaluate_grasp(pts, nrm, mu, np.zeros(3), MAX_RADIUS).volume for mu in (0.1, 0.3, 0.5, 0.8, 1.2)]
    assert all(b >= a * (1 - 1e-9) for a, b in zip(vols, vols[1:], strict=False))
    assert vols[-1] > vols[0]


def test_zero_friction_gives_zero_volume_with_a_reason():
    pts, nrm = box_four_contacts()
    q = evaluate_grasp(pts, nrm, 0.0, np.zeros(3), MAX_RADIUS)
    assert q.volume == 0.0 and not q.force_closure
    assert "mu = 0" in q.reason


@pytest.mark.parametrize(
    ("pts", "nrm", "words"),
    [
        (np.zeros((0, 3)), np.zeros((0, 3)), "no contacts"),
        (np.array([[30.0, 0, 0]]), np.array([[-1.0, 0, 0]]), "one point contact"),
        (np.array([[30.0, 0, 0]] * 3), np.array([[-1.0, 0, 0]] * 3), "coincident"),
        (np.array([[30.0, 0, 0], [-30, 0, 0]] * 2), np.array([[-1.0, 0, 0], [1, 0, 0]] * 2), "two distinct"),
    ],
)
def test_degenerate_sets_return_zero_volume_and_a_reason_without_raising(pts, nrm, words):
    q = evaluate_grasp(pts, nrm, 0.5, np.zeros(3), MAX_RADIUS)
    assert q.volume == 0.0 and q.epsilon == 0.0 and not q.force_closure
    assert words in q.reason


def test_three_contacts_in_one_plane_span_six_dimensions():
    r = 30.0
    ang = np.radians([90.0, 210.0, 330.0])
    pts = np.stack([r * np.cos(ang), np.zeros(3), r * np.sin(ang)], axis=1)
    q = evaluate_grasp(pts, -pts / r, 0.5, np.zeros(3), r)
    assert q.rank == 6 and q.volume > 0 and q.force_closure


def test_batch_evaluation_matches_one_by_one_and_pads():
    box = box_four_contacts()
    pair = (np.array([[-30.0, 0, 0], [30.0, 0, 0]]), np.array([[1.0, 0, 0], [-1.0, 0, 0]]))
    batch = evaluate_grasps([box, pair], 0.5, np.zeros(3), MAX_RADIUS)
    single = evaluate_grasp(*box, 0.5, np.zeros(3), MAX_RADIUS)
    assert batch.volume[0] == pytest.approx(single.volume, rel=1e-12)
    assert batch.volume[1] == 0.0 and batch.force_closure.tolist() == [True, False]
    assert batch[0].num_contacts == 4 and batch[1].rank == 5
    padded_p = np.zeros((2, 4, 3))
    padded_n = np.tile([1.0, 0, 0], (2, 4, 1))
    padded_p[0], padded_n[0] = box
    padded_p[1, :2], padded_n[1, :2] = pair
    again = evaluate_padded(padded_p, padded_n, np.array([4, 2]), 0.5, np.zeros(3), MAX_RADIUS)
    np.testing.assert_allclose(again.volume, batch.volume, rtol=1e-12)


def test_pool_quality_counts_only_force_closed_grasps():
    assert pool_quality(np.array([1.0, 2.0, 4.0]), np.array([True, False, True])) == 5.0


def test_a_large_batch_built_on_threads_gives_exactly_the_serial_results(monkeypatch):
    from studio.grasp import quality

    rng = np.random.default_rng(4)
    grasps = []
    for _ in range(2 * quality.THREADED_MIN_HULLS):
        pts, nrm = box_four_contacts()
        grasps.append((pts + rng.normal(0.0, 2.0, pts.shape), nrm))
    monkeypatch.setattr(quality.os, "sched_getaffinity", lambda _pid: {0, 1}, raising=False)
    assert quality._hull_threads(len(grasps)) == 2  # the threaded path, whatever this machine has
    threaded = evaluate_grasps(grasps, 0.5, np.zeros(3), MAX_RADIUS)
    monkeypatch.setattr(quality, "THREADED_MIN_HULLS", 10**9)
    serial = evaluate_grasps(grasps, 0.5, np.zeros(3), MAX_RADIUS)
    np.testing.assert_array_equal(threaded.volume, serial.volume)
    np.testing.assert_array_equal(threaded.epsilon, serial.epsilon)
    assert threaded.reasons == serial.reasons and threaded.force_closure.all()
