"""The household object library: 18 objects (13 YCB stand-ins, 5 designed) in mm and g, with a registry.

The paper's KIT meshes cannot be fetched here, so the library follows the YCB object table
(Calli et al., IEEE RAM 2015) for the stand-ins and states an engineering assumption for each
designed object. Every mesh is procedural (objects/shape.py), z up, origin at its resting base
centre. Friction coefficients are engineering assumptions against a printed PLA fingertip.
Objects are built on first use and kept for the process's lifetime.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np

from objects import shape
from objects.household import LIGHT_MASS_G, HouseholdObject
from objects.user import UserLibrary
from studio.errors import ObjectError

_YCB = ("YCB object set, Calli et al., 'Benchmarking in Manipulation Research Using the Yale-CMU-Berkeley "
        "Object and Model Set', IEEE Robotics & Automation Magazine 22(3):36-52, 2015, object table")
_Z = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class ObjectSpec:
    """How one library object is built, and the volume its stated dimensions imply.

    `reference_volume_mm3` is computed from the stated dimensions of the ideal smooth shape
    (a cylinder, a rounded box, the smooth revolved outline); `volume_tolerance_ratio` covers the
    faceting and rounding of the mesh and is what the tests hold the mesh to.
    """

    name: str
    description: str
    source: str
    mass_g: float
    friction_ratio: float
    tags: tuple[str, ...]
    build: Callable[[], shape.Construction]
    reference_volume_mm3: float
    volume_tolerance_ratio: float
    wall_mm: float | None = None
    long_axis: tuple[float, float, float] | None = None

    def make(self) -> HouseholdObject:
        """Build the mesh and the object."""
        construction = self.build()
        tags = self.tags + (("light",) if self.mass_g <= LIGHT_MASS_G and "light" not in self.tags else ())
        return HouseholdObject(
            name=self.name, description=self.description, source=self.source, mass_g=self.mass_g,
            friction_ratio=self.friction_ratio, tags=tags, mesh=construction.mesh, wall_mm=self.wall_mm,
            long_axis=self.long_axis, piece_points=construction.pieces,
        )


# ------------------------------------------------------------------------- shapes and volumes


def _cyl_volume(d: float, h: float) -> float:
    return math.pi * d * d / 4.0 * h


def _sphere_volume(d: float) -> float:
    return math.pi * d ** 3 / 6.0


def _can(d: float, h: float, chamfer: float, name: str) -> Callable[[], shape.Construction]:
    return lambda: shape.cylinder_can(d, h, chamfer, name=name)


def _box(x: float, y: float, z: float, r: float, name: str, rv: float | None = None):
    sections = shape.rounded_box_sections(x, y, z, r, rv)
    return (lambda: shape.lofted_solid(sections, name=name)), shape.sections_volume_mm3(sections)


def _ball(d: float) -> Callable[[], shape.Construction]:
    return lambda: shape.sphere(d)


def pet_bottle_profile(steps: int) -> np.ndarray:
    """Outline (r, z) mm of an empty 500 mL PET water bottle: body, domed shoulder, neck ring, cap.

    Engineering assumption, sized on a common 500 mL bottle: body Ø65 to 120 mm, an elliptical
    shoulder to the Ø27 neck at 172 mm, a Ø33 neck support ring, a Ø30 cap to 205 mm.
    """
    base = shape.elliptical_arc(29.5, 3.0, 3.0, 3.0, -90.0, 0.0, steps)  # rounded heel
    shoulder = shape.elliptical_arc(13.5, 120.0, 19.0, 52.0, 0.0, 90.0, 2 * steps)
    neck = [(13.5, 175.0), (16.5, 175.0), (16.5, 177.5), (13.5, 177.5), (13.5, 184.0)]
    cap = [(15.0, 184.0), (15.0, 204.0), (14.0, 205.0), (0.0, 205.0)]
    return np.vstack([[[0.0, 0.0]], base, shoulder, neck, cap])


def soda_can_profile(steps: int) -> np.ndarray:
    """Outline (r, z) mm of a 330 mL aluminium drink can (Ø66.2 x 115 mm).

    Engineering assumption after the common 330 mL can: a Ø50 standing ring, the body, a tapered
    neck to the Ø55 lid. The domed recess under the base is filled (it never touches a finger).
    """
    heel = shape.elliptical_arc(27.1, 7.0, 6.0, 7.0, -90.0, 0.0, steps)
    return np.vstack([[[0.0, 0.0]], [[25.0, 0.0]], heel[1:], [[33.1, 101.0], [28.5, 110.5], [27.5, 115.0],
                                                              [0.0, 115.0]]])


def mustard_sections(steps: int) -> np.ndarray:
    """Rounded-rectangle sections (z, a, b, c) mm of the mustard bottle stand-in (85 x 50 x 175 mm).

    A squeeze bottle: 85 x 50 mm body with rounded corners (r 20), a shoulder from 130 to 150 mm that
    blends into a Ø30 cap, the cap to 162 mm and a tapered nozzle to 175 mm.
    """
    rho = 4.0
    phi = np.radians(np.linspace(0.0, 90.0, steps + 1))
    s = rho * np.sin(phi)
    heel = np.column_stack([rho * (1 - np.cos(phi)), 42.5 - rho + s, 25.0 - rho + s, 20.0 - rho + s])
    t = np.linspace(0.0, 1.0, 2 * steps + 1)[1:]
    ease = 0.5 - 0.5 * np.cos(math.pi * t)
    shoulder = np.column_stack([130.0 + 20.0 * t, 42.5 + (15.0 - 42.5) * ease, 25.0 + (15.0 - 25.0) * ease,
                                20.0 + (15.0 - 20.0) * ease])
    top = np.array([[162.0, 15.0, 15.0, 15.0], [163.0, 9.0, 9.0, 9.0], [175.0, 3.0, 3.0, 3.0]])
    return np.vstack([heel, [[130.0, 42.5, 25.0, 20.0]], shoulder, top])


#: Mug body Ø80 x 82 mm, 4 mm wall, 6 mm floor; handle roots at 20 and 64 mm, 9 mm thick, 4 mm stub.
_MUG = (80.0, 82.0, 4.0, 6.0, 20.0, 64.0, 9.0, 4.0)
#: Cup: Ø55 base, Ø80 rim, 100 mm tall, 0.4 mm wall, 0.6 mm floor.
_CUP = (55.0, 80.0, 100.0, 0.4, 0.6)


def _mug() -> shape.Construction:
    return shape.mug(*_MUG, name="mug")


def _mug_volume() -> float:
    d, h, wall, floor, z1, z2, t, stub = _MUG
    cup = shape.cup_profile(d, d, h, wall, floor, base_chamfer_mm=1.5)
    return shape.profile_volume_mm3(cup) + shape.handle_volume_mm3(d, z1, z2, t, stub)


def _cup() -> shape.Construction:
    return shape.open_cup(shape.cup_profile(*_CUP), name="plastic_cup")


def _revolved(fn: Callable[[int], np.ndarray], name: str) -> Callable[[], shape.Construction]:
    return lambda: shape.revolved_solid(fn, name=name)


def _smooth_revolved_volume(fn: Callable[[int], np.ndarray]) -> float:
    return shape.profile_volume_mm3(fn(256))


def _specs() -> tuple[ObjectSpec, ...]:
    cracker, cracker_v = _box(158.0, 60.0, 210.0, 2.0, "cracker_box")
    sugar, sugar_v = _box(89.0, 38.0, 175.0, 2.0, "sugar_box")
    meat, meat_v = _box(97.0, 50.0, 82.0, 3.0, "potted_meat_can", rv=12.0)
    brick, brick_v = _box(75.0, 50.0, 50.0, 2.0, "foam_brick")
    return (
        ObjectSpec("chips_can", "Tall cardboard chips tube (Pringles-like), upright.",
                   f"{_YCB}: 001 chips can, Ø75 x 250 mm, 205 g", 205.0, 0.5, ("cylindrical", "can"),
                   _can(75.0, 250.0, 2.0, "chips_can"), _cyl_volume(75.0, 250.0), 0.01, long_axis=_Z),
        ObjectSpec("master_chef_can", "Wide steel coffee can, upright; near the widest grasp.",
                   f"{_YCB}: 002 master chef can, Ø102 x 139 mm, 414 g", 414.0, 0.4, ("cylindrical", "can"),
                   _can(102.0, 139.0, 2.0, "master_chef_can"), _cyl_volume(102.0, 139.0), 0.01, long_axis=_Z),
        ObjectSpec("cracker_box", "Cardboard cracker box standing on its 158 x 60 mm end; grasp across 60 mm.",
                   f"{_YCB}: 003 cracker box, 60 x 158 x 210 mm, 411 g", 411.0, 0.5, ("box",),
                   cracker, cracker_v, 0.01, long_axis=_Z),
        ObjectSpec("sugar_box", "Cardboard sugar box standing on its 89 x 38 mm end.",
                   f"{_YCB}: 004 sugar box, 38 x 89 x 175 mm, 514 g", 514.0, 0.5, ("box",),
                   sugar, sugar_v, 0.01, long_axis=_Z),
        ObjectSpec("tomato_soup_can", "Steel soup can, full, upright.",
                   f"{_YCB}: 005 tomato soup can, Ø66 x 101 mm, 349 g", 349.0, 0.4, ("cylindrical", "can"),
                   _can(66.0, 101.0, 1.5, "tomato_soup_can"), _cyl_volume(66.0, 101.0), 0.01, long_axis=_Z),
        ObjectSpec("mustard_bottle", "Full plastic squeeze bottle, 85 x 50 mm body, shoulder, cap and nozzle.",
                   f"{_YCB}: 006 mustard bottle, 50 x 85 x 175 mm, 603 g; shoulder, cap and nozzle shape "
                   "engineering assumption", 603.0, 0.4, ("bottle",),
                   lambda: shape.lofted_solid(mustard_sections, name="mustard_bottle"),
                   shape.sections_volume_mm3(mustard_sections), 0.01, long_axis=_Z),
        ObjectSpec("tuna_fish_can", "Short, wide steel tuna can, upright.",
                   f"{_YCB}: 007 tuna fish can, Ø85 x 33 mm, 171 g", 171.0, 0.4, ("cylindrical", "can"),
                   _can(85.0, 33.0, 1.5, "tuna_fish_can"), _cyl_volume(85.0, 33.0), 0.015, long_axis=_Z),
        ObjectSpec("potted_meat_can", "Rounded rectangular steel can (Spam-like), upright.",
                   f"{_YCB}: 010 potted meat can, 50 x 97 x 82 mm, 370 g; corner radii engineering "
                   "assumption (12 mm vertical, 3 mm top and bottom)", 370.0, 0.4, ("box", "can"),
                   meat, meat_v, 0.01, long_axis=_Z),
        ObjectSpec("apple", "Plastic replica apple, modelled as a hollow sphere.",
                   f"{_YCB}: 013 apple, Ø75 mm, 68 g; hollow with a 4 mm wall: engineering assumption "
                   "(the wall a 0.95 g/cm³ polyethylene shell of that mass would have)", 68.0, 0.5,
                   ("round", "sphere"), _ball(75.0), _sphere_volume(75.0), 0.015, wall_mm=4.0),
        ObjectSpec("mug", "Plastic mug with a D-shaped handle on +x; open, concave.",
                   f"{_YCB}: 025 mug, Ø80 x 82 mm body, 118 g; 4 mm wall, 6 mm floor and the handle "
                   "(44 mm between its roots, 31 mm reach, 12 x 9 mm section) engineering assumption; "
                   "the mass at this volume implies 1.07 g/cm³ (a PP/ABS mug)",
                   118.0, 0.4, ("cylindrical", "concave", "handle", "cup"), _mug, _mug_volume(), 0.01),
        ObjectSpec("tennis_ball", "Tennis ball: a hollow rubber core with felt.",
                   f"{_YCB}: 056 tennis ball, Ø64.7 mm, 58 g; 3.5 mm wall (rubber core ~3.2 mm plus felt) "
                   "engineering assumption", 58.0, 0.7, ("round", "sphere"), _ball(64.7),
                   _sphere_volume(64.7), 0.015, wall_mm=3.5),
        ObjectSpec("golf_ball", "Golf ball, solid (dimples not modelled).",
                   f"{_YCB}: 058 golf ball, Ø42.7 mm, 46 g", 46.0, 0.4, ("round", "sphere"),
                   _ball(42.7), _sphere_volume(42.7), 0.015),
        ObjectSpec("foam_brick", "Light foam brick lying on its 75 x 50 mm face.",
                   f"{_YCB}: 061 foam brick, 50 x 75 x 50 mm, 28 g", 28.0, 0.8, ("box", "soft"),
                   brick, brick_v, 0.01),
        ObjectSpec("pet_bottle_500ml_empty", "Empty 500 mL PET water bottle with neck ring and cap; "
                   "the paper's hard case (a thin shell of 20 g).",
                   "engineering assumption: a common 500 mL PET bottle, Ø65 x 205 mm with cap, 20 g (bottle "
                   "~18 g + cap ~2 g); a 0.35 mm shell, which at this area implies 1.4 g/cm³, PET's density",
                   20.0, 0.35, ("bottle", "cylindrical", "thin_wall"), _revolved(pet_bottle_profile,
                   "pet_bottle_500ml_empty"), _smooth_revolved_volume(pet_bottle_profile), 0.01,
                   wall_mm=0.35, long_axis=_Z),
        ObjectSpec("plastic_cup", "Disposable 350 mL plastic cup, tapered, open; very light and concave.",
                   "engineering assumption: a common 12 oz polypropylene cup, Ø80 rim, Ø55 base, 100 mm, "
                   "0.4 mm wall, 9 g (implying 0.91 g/cm³, polypropylene)", 9.0, 0.35,
                   ("cylindrical", "concave", "cup", "thin_wall"), _cup,
                   shape.profile_volume_mm3(shape.cup_profile(*_CUP)), 0.01),
        ObjectSpec("soda_can_empty", "Empty 330 mL aluminium drink can; light, thin-walled.",
                   "engineering assumption: a standard 330 mL can, Ø66.2 x 115 mm, 13 g empty (body and lid); "
                   "a 0.17 mm shell (implying 2.7 g/cm³, aluminium)", 13.0, 0.3, ("cylindrical", "can", "thin_wall"),
                   _revolved(soda_can_profile, "soda_can_empty"), _smooth_revolved_volume(soda_can_profile),
                   0.01, wall_mm=0.17, long_axis=_Z),
        ObjectSpec("ping_pong_ball", "Table-tennis ball: the lightest object, a thin spherical shell.",
                   "engineering assumption after the ITTF ball rules: Ø40 mm, 2.7 g; a 0.4 mm shell "
                   "(implying 1.4 g/cm³, celluloid/ABS)", 2.7, 0.4, ("round", "sphere", "thin_wall"),
                   _ball(40.0), _sphere_volume(40.0), 0.015, wall_mm=0.4),
        ObjectSpec("foam_cylinder", "Cylinder of polyurethane foam, Ø60 x 120 mm: light and grippy.",
                   "engineering assumption: upholstery foam at 30 kg/m³, Ø60 x 120 mm -> 10 g",
                   10.0, 0.9, ("cylindrical", "soft"), _can(60.0, 120.0, 1.0, "foam_cylinder"),
                   _cyl_volume(60.0, 120.0), 0.01, long_axis=_Z),
    )


SPECS: tuple[ObjectSpec, ...] = _specs()
_BY_NAME = {s.name: s for s in SPECS}


def object_names() -> list[str]:
    """Names of the library objects, in the library's stable order."""
    return [s.name for s in SPECS]


def all_object_names() -> list[str]:
    """The library's objects, then the user's imported ones (objects.user)."""
    return object_names() + [n for n in UserLibrary().names() if n not in _BY_NAME]


def get_spec(name: str) -> ObjectSpec:
    """The spec of one object (its reference volume and tolerance), by name."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ObjectError(_unknown(name)) from None


def get_object(name: str) -> HouseholdObject:
    """The library object called `name`, else the user's imported object of that name (objects.user).

    Raises:
        ObjectError: for an unknown name, listing the known names (and the closest one).
    """
    if name in _BY_NAME:
        return _library_object(name)
    user = UserLibrary()
    if name in user.names():
        return user.get(name)
    raise ObjectError(_unknown(name))


@cache
def _library_object(name: str) -> HouseholdObject:
    return _BY_NAME[name].make()


def list_objects() -> list[HouseholdObject]:
    """All 18 objects, in the library's stable order."""
    return [_library_object(n) for n in object_names()]


def objects_with_tag(tag: str) -> list[HouseholdObject]:
    """The objects carrying `tag`, in library order.

    Raises:
        ObjectError: for a tag no object carries, listing the tags in use.
    """
    found = [o for o in list_objects() if tag in o.tags]
    if not found:
        raise ObjectError(f"no object has tag {tag!r}; tags in use: {', '.join(all_tags())}")
    return found


def all_tags() -> list[str]:
    """Every tag used by the library, sorted."""
    return sorted({t for o in list_objects() for t in o.tags})


def _unknown(name: str) -> str:
    user = UserLibrary().names()
    close = difflib.get_close_matches(name, object_names() + user, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    mine = f"; your imported objects: {', '.join(user)}" if user else ""
    return f"unknown object {name[:60]!r}.{hint} Available names: {', '.join(object_names())}{mine}"
