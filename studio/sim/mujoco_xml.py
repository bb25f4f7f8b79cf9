"""The MJCF text of a MuJoCo trial: the design's gripper (cad.mjcf) on a mocap mount, the table and the object.

Plain XML (no mujoco import): `mujoco_scene.MjScene` loads what this module writes.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from cad.mjcf import Recipe, mjcf_package_files
from studio.cache import BoundedCache
from studio.design import GripperDesign
from studio.sim.layout import ObjectModel

#: Contact softness (time constant, damping ratio); 2·dt is the stiffest MuJoCo allows.
CONTACT_SOLREF = (0.004, 1.0)
MOUNT_SOLREF = (0.004, 1.0)

#: (design, mechanism, recipe) -> the gripper's MJCF package without visual meshes
_MODELS: BoundedCache[tuple[GripperDesign, str, Recipe], dict[str, bytes]] = BoundedCache(16)


def gripper_files(design: GripperDesign, mechanism: str, recipe: Recipe) -> dict[str, bytes]:
    """The MJCF package without visual meshes, built once per design, mechanism and recipe."""
    return _MODELS.get_or_make((design, mechanism, recipe), lambda: mjcf_package_files(
        design, "draft", mechanism=mechanism, visual=False, recipe=recipe))


def _fmt(values: Sequence[float] | np.ndarray) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _mount_palm(root: ET.Element) -> None:
    """Free the palm and weld it to a mocap mount: the mount moves kinematically, the palm follows
    through a stiff soft weld and so has a velocity (a teleported mocap palm has none, and the
    fingers' contacts lost the object on the lift)."""
    world = root.find("worldbody")
    palm = root.find("worldbody/body[@name='palm']")
    assert world is not None and palm is not None
    del palm.attrib["mocap"]
    palm.insert(0, ET.Element("freejoint", name="palm_free"))
    ET.SubElement(world, "body", name="mount", mocap="true", pos="0 0 0")
    equality = root.find("equality")
    if equality is None:
        equality = ET.SubElement(root, "equality")
    ET.SubElement(equality, "weld", name="mount_weld", body1="palm", body2="mount", solref=_fmt(MOUNT_SOLREF))


def add_scene(root: ET.Element, om: ObjectModel | None, pos: np.ndarray, wxyz: Sequence[float],
               margin_m: float = 0.0) -> None:
    """The mount, the table plane and the object (one convex mesh per piece) into the gripper's `<mujoco>`."""
    world = root.find("worldbody")
    asset = root.find("asset")
    assert world is not None and asset is not None
    _mount_palm(root)
    mu_table = om.friction_ratio if om is not None else 1.0
    # MuJoCo takes the higher-priority geom's friction: table-object and finger-object contacts get
    # pybullet's products (the table is neutral there, 1.0 × μ_object; fingers μ_finger × μ_object)
    ET.SubElement(world, "geom", name="table", type="plane", size="3 3 0.1", contype="1", conaffinity="1",
                  priority="2", friction=f"{mu_table:.9g} 0.005 0.0001", solref=_fmt(CONTACT_SOLREF))
    if om is None:
        return
    body = ET.SubElement(world, "body", name="object", pos=_fmt(pos), quat=_fmt(wxyz))
    ET.SubElement(body, "freejoint", name="object_free")
    i = np.asarray(om.inertia_kg_m2, dtype=float)
    if i.shape == (3,):
        i = np.diag(i)
    ET.SubElement(body, "inertial", pos=_fmt(om.com_m), mass=f"{om.mass_kg:.9g}",
                  fullinertia=_fmt((i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2])))
    finger_mu = float(root.find("default/default/geom[@friction]").get("friction").split()[0])  # type: ignore[union-attr]
    for k, piece in enumerate(om.pieces_m):
        ET.SubElement(asset, "mesh", name=f"object_piece_{k}", vertex=_fmt(np.asarray(piece).ravel()))
        ET.SubElement(body, "geom", name=f"object_collision_{k}", type="mesh", mesh=f"object_piece_{k}",
                      contype="1", conaffinity="1", priority="1", solref=_fmt(CONTACT_SOLREF),
                      friction=f"{finger_mu * om.friction_ratio:.9g} 0.005 0.0001", group="2",
                      margin=f"{margin_m:.9g}")
