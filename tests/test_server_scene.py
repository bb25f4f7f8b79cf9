"""MeshGroup sends a pose only when it changed, and the batch conversion matches viser's own."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from studio.server.scene import MeshGroup, pose_to_viser, poses_to_viser


class _Node:
    """Records every property a MeshGroup sets on a scene node."""

    def __init__(self, **props):
        self.__dict__["sets"] = []
        self.__dict__.update(props)

    def __setattr__(self, name, value):
        self.sets.append(name)
        self.__dict__[name] = value

    def remove(self):
        pass


class _Scene:
    def add_mesh_simple(self, name, vertices, faces, **props):
        return _Node(vertices=vertices, faces=faces, wxyz=props.get("wxyz", (1.0, 0, 0, 0)),
                     position=props.get("position", (0.0, 0, 0)))


def _pose(seed: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = np.random.default_rng(seed).normal(0, 50, 3)
    return T


def test_the_batch_conversion_gives_viser_s_quaternion_and_metres():
    Ts = np.stack([_pose(s) for s in range(6)])
    wxyz, pos = poses_to_viser(Ts)
    for T, q, p in zip(Ts, wxyz, pos, strict=True):
        q_ref, p_ref = pose_to_viser(T)
        assert min(np.abs(q - q_ref).max(), np.abs(q + q_ref).max()) < 1e-9  # q and -q are one rotation
        assert np.allclose(p, p_ref) and np.allclose(p, T[:3, 3] / 1000.0)


def test_only_the_nodes_whose_pose_changed_are_sent():
    group = MeshGroup(_Scene(), "/g")  # type: ignore[arg-type]
    box = trimesh.creation.box((1, 2, 3))
    group.set_meshes({"a": box}, {"a0": "a", "a1": "a"})
    poses = {"a0": _pose(1), "a1": _pose(2)}
    group.set_poses(poses)
    first = {k: list(n.sets) for k, n in group.nodes.items()}
    assert all(s.count("wxyz") == 1 and s.count("position") == 1 for s in first.values())
    group.set_poses({"a0": poses["a0"].copy(), "a1": _pose(3)})  # a0 unchanged, a1 moved
    assert group.nodes["a0"].sets == first["a0"]
    assert group.nodes["a1"].sets.count("position") == 2
    assert np.allclose(group.nodes["a1"].position, _pose(3)[:3, 3] / 1000.0)
    # a pose set another way (the replay's wxyz path) is not remembered: the next set_poses sends again
    group.set_poses_wxyz(["a0"], np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]))
    group.set_poses({"a0": poses["a0"]})
    assert np.allclose(group.nodes["a0"].position, poses["a0"][:3, 3] / 1000.0)


def test_a_pose_that_only_moved_sends_its_position_alone():
    group = MeshGroup(_Scene(), "/g")  # type: ignore[arg-type]
    group.set_meshes({"a": trimesh.creation.box((1, 2, 3))}, {"a0": "a"})
    T = _pose(4)
    group.set_poses({"a0": T})
    node = group.nodes["a0"]
    q = np.array(node.wxyz)
    moved = T.copy()
    moved[:3, 3] += (0.0, 0.0, 12.5)  # a length slider: the link beyond it moves, it does not turn
    group.set_poses({"a0": moved})
    assert node.sets.count("wxyz") == 1 and node.sets.count("position") == 2
    assert np.allclose(node.position, moved[:3, 3] / 1000.0) and np.array_equal(node.wxyz, q)
    turned = moved.copy()
    turned[:3, :3] = Rotation.from_rotvec((0.0, 0.3, 0.0)).as_matrix() @ moved[:3, :3]
    group.set_poses({"a0": turned})
    assert node.sets.count("wxyz") == 2 and node.sets.count("position") == 3
    q_ref, p_ref = pose_to_viser(turned)
    assert min(np.abs(node.wxyz - q_ref).max(), np.abs(node.wxyz + q_ref).max()) < 1e-9
    assert np.allclose(node.position, p_ref)


class _ViewScene(_Scene):
    def __init__(self):
        self.frames = []

    def add_frame(self, name, **props):
        self.frames.append(_Node(wxyz=(1.0, 0, 0, 0), position=(0.0, 0, 0)))
        return self.frames[-1]


def test_a_layout_the_view_already_shows_is_not_sent_again():
    from studio.server.scene import StudioView

    scene = _ViewScene()
    view = StudioView(scene)  # type: ignore[arg-type]
    frame = scene.frames[0]
    obj = trimesh.creation.icosphere()
    view.set_layout(_pose(5), obj, _pose(6))
    sent, node = list(frame.sets), view.object_node
    view.set_layout(_pose(5), obj, _pose(6))  # the same layout again (a drag re-sends it every rebuild)
    assert frame.sets == sent and view.object_node is node and node.sets == []
    view.set_layout(_pose(7), obj, _pose(6))  # the gripper moved
    assert frame.sets.count("position") == sent.count("position") + 1
    other = trimesh.creation.box((1, 1, 1))  # another object where the first one stood
    view.set_layout(_pose(7), other, _pose(6))
    assert view.object_node is not node and view.object_node is not None
    view.set_layout(_pose(7), None, None)  # no object
    assert view.object_node is None
