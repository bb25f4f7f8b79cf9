"""What the Fig. 13 study runs: its configuration, the networks it compares and the objects it grasps.

Pure data and numpy (no physics engine): a `StudyConfig` is plain data with a JSON round trip; the
study's tasks are built from it (`studio.study.tasks`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from objects import shape
from objects.household import HouseholdObject
from objects.library import get_object, object_names
from studio.design import GripperDesign, design_from_mapping
from studio.errors import StudioError
from studio.mechanism import FingerMechanism, MotorModel
from studio.sim.layout import PALM_CLEARANCE_M

#: The networks compared, by label: four registered networks, and the sequential network with its
#: tendon force scaled so that its joint torques equal the movable pulley's.
NETWORKS: tuple[str, ...] = ("movable_pulley", "sequential", "sequential_equal_torque", "coupled", "spring_tendon")
EQUAL_TORQUE = "sequential_equal_torque"
#: The light library objects, standing as the library gives them.
LIBRARY_OBJECTS: tuple[str, ...] = ("pet_bottle_500ml_empty", "plastic_cup", "soda_can_empty", "ping_pong_ball",
                                    "foam_cylinder")
#: The thin-walled test cylinder: wall, height, chamfer [mm], friction against PLA, PET density [g/mm³].
CYLINDER_WALL_MM = 0.5
CYLINDER_HEIGHT_MM = 120.0
CYLINDER_CHAMFER_MM = 1.0
CYLINDER_FRICTION_RATIO = 0.4
CYLINDER_DENSITY_G_MM3 = 1.38e-3
CYLINDER_PREFIX = "cylinder_"
ENGINES = ("mujoco", "pybullet")
TRIALS = ("close", "lift")


class StudyError(StudioError):
    """A study that cannot be run as configured (a bad field, a folder of another study)."""


def cylinder_name(diameter_mm: float) -> str:
    return f"{CYLINDER_PREFIX}{diameter_mm:g}mm"


@lru_cache(maxsize=16)
def thin_cylinder(diameter_mm: float) -> HouseholdObject:
    """A standing thin-walled cylinder (0.5 mm wall, 120 mm tall, closed ends) of PET's density."""
    if not (math.isfinite(diameter_mm) and 10.0 <= diameter_mm <= 200.0):
        raise StudyError(f"cylinder diameter_mm={diameter_mm!r} is not allowed; give 10 to 200 mm")
    c = shape.cylinder_can(diameter_mm, CYLINDER_HEIGHT_MM, CYLINDER_CHAMFER_MM, name=cylinder_name(diameter_mm))
    r, h, t = diameter_mm / 2, CYLINDER_HEIGHT_MM, CYLINDER_WALL_MM
    shell_mm3 = math.pi * (r * r - (r - t) ** 2) * h + 2 * math.pi * (r - t) ** 2 * t
    return HouseholdObject(
        name=cylinder_name(diameter_mm),
        description=f"Thin-walled cylinder Ø{diameter_mm:g} x {h:g} mm, {t:g} mm wall.",
        source="study test shape: a closed PET shell", mass_g=shell_mm3 * CYLINDER_DENSITY_G_MM3,
        friction_ratio=CYLINDER_FRICTION_RATIO, tags=("cylindrical", "thin_wall", "light"), mesh=c.mesh,
        wall_mm=t, long_axis=(0.0, 0.0, 1.0), piece_points=c.pieces)


@lru_cache(maxsize=64)
def study_object(name: str, mass_g: float) -> HouseholdObject:
    """A library object or `cylinder_<D>mm`, at `mass_g` (its inertia scales with the mass)."""
    if name.startswith(CYLINDER_PREFIX) and name.endswith("mm"):
        try:
            base = thin_cylinder(float(name[len(CYLINDER_PREFIX):-2]))
        except ValueError:
            raise StudyError(f"object {name!r} is not allowed; a cylinder is named like cylinder_60mm") from None
    else:
        base = get_object(name)
    return dataclasses.replace(base, mass_g=float(mass_g))


def object_diameter_mm(name: str) -> float:
    """A cylinder's diameter, or a library object's narrower footprint side [mm]."""
    if name.startswith(CYLINDER_PREFIX):
        return float(name[len(CYLINDER_PREFIX):-2])
    sx, sy, _ = get_object(name).size_mm
    return round(min(sx, sy), 1)


def equal_torque_factor(design: GripperDesign) -> float:
    """The factor on the sequential network's tendon force at which its joint torques equal the
    movable pulley's (both laws are linear in the force; derived from the registry, joint by joint)."""
    mp = FingerMechanism.from_design(design, "movable_pulley").joint_torques_nmm(1.0)
    seq = FingerMechanism.from_design(design, "sequential").joint_torques_nmm(1.0)
    ratio = np.asarray(mp, dtype=float) / np.asarray(seq, dtype=float)
    if not np.allclose(ratio, ratio[0], rtol=1e-9):
        raise StudyError(f"equal torque: the joint torque ratios {ratio.tolist()} differ between the joints; "
                         "no single tendon force equalises both")
    return float(ratio[0])


def network_design(design: GripperDesign, network: str) -> tuple[GripperDesign, str]:
    """The design and registered mechanism that simulate the network labelled `network`."""
    if network not in NETWORKS:
        raise StudyError(f"network {network!r} is not allowed; choose from: {', '.join(NETWORKS)}")
    if network != EQUAL_TORQUE:
        return design, network
    force = equal_torque_factor(design) * MotorModel.from_design(design).max_force_n
    return dataclasses.replace(design, tendon_force_limit_n=force), "sequential"


@dataclass(frozen=True)
class StudyConfig:
    """The study's grid: networks x objects (library and cylinders) x masses x palm gaps x seeds."""

    networks: tuple[str, ...] = NETWORKS
    objects: tuple[str, ...] = LIBRARY_OBJECTS
    cylinders_mm: tuple[float, ...] = (40.0, 60.0, 90.0)
    masses_g: tuple[float, ...] = (3.0, 300.0)
    gaps: int = 20
    seeds: int = 5
    trial: str = "close"
    engine: str = "mujoco"
    design: Mapping[str, Any] = field(default_factory=dict)  # field overrides of the default design

    def __post_init__(self) -> None:
        for name in ("networks", "objects", "cylinders_mm", "masses_g"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        object.__setattr__(self, "design", dict(self.design))
        self.validate()

    @classmethod
    def full(cls) -> StudyConfig:
        return cls()

    @classmethod
    def quick(cls) -> StudyConfig:
        return cls(objects=("pet_bottle_500ml_empty",), cylinders_mm=(50.0, 80.0), masses_g=(3.0, 300.0),
                   gaps=4, seeds=1)

    def validate(self) -> None:
        def bad(name: str, value: object, allowed: str) -> StudyError:
            return StudyError(f"{name}={value!r} is not allowed; {allowed}")

        for n in self.networks:
            if n not in NETWORKS:
                raise bad("networks", n, f"choose from: {', '.join(NETWORKS)}")
        if not self.networks or len(set(self.networks)) != len(self.networks):
            raise bad("networks", ",".join(self.networks), "give one or more distinct networks")
        known = object_names()
        for o in self.objects:
            if o not in known:
                raise bad("objects", o, "give library objects (studio objects) or cylinders like cylinder_60mm")
        for d in self.cylinders_mm:
            if not (math.isfinite(d) and 10.0 <= d <= 200.0):
                raise bad("cylinders_mm", d, "give diameters from 10 to 200 mm")
        if not self.objects and not self.cylinders_mm:
            raise bad("objects", "", "give at least one object or cylinder")
        for m in self.masses_g:
            if not (math.isfinite(m) and 0.1 <= m <= 5000.0):
                raise bad("masses_g", m, "give masses from 0.1 to 5000 g")
        if not self.masses_g:
            raise bad("masses_g", "", "give at least one mass")
        if not 1 <= self.gaps <= 200:
            raise bad("gaps", self.gaps, "give 1 to 200")
        if not 1 <= self.seeds <= 1000:
            raise bad("seeds", self.seeds, "give 1 to 1000")
        if self.trial not in TRIALS:
            raise bad("trial", self.trial, f"choose from: {', '.join(TRIALS)}")
        if self.engine not in ENGINES:
            raise bad("engine", self.engine, f"choose from: {', '.join(ENGINES)}")

    def base_design(self) -> GripperDesign:
        return design_from_mapping(self.design) if self.design else GripperDesign()

    def object_names(self) -> tuple[str, ...]:
        return (*self.objects, *(cylinder_name(d) for d in self.cylinders_mm))

    def gaps_mm(self) -> list[float]:
        """The palm gaps: `gaps` equal steps from the palm clearance to the proximal link's far end."""
        d = self.base_design()
        lo, hi = PALM_CLEARANCE_M * 1e3, d.knuckle_length_mm + d.proximal_length_mm
        return [round(float(g), 3) for g in np.linspace(lo, hi, self.gaps)] if self.gaps > 1 else [lo]

    def num_tasks(self) -> int:
        return len(self.networks) * len(self.object_names()) * len(self.masses_g) * self.gaps * self.seeds

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in out.items()}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StudyConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        extra = sorted(set(data) - known)
        if extra:
            raise StudyError(f"study config field {extra[0]!r} is unknown; allowed: {', '.join(sorted(known))}")
        return cls(**dict(data))

    def differences(self, other: StudyConfig) -> list[str]:
        """The fields in which two configurations differ, as 'name: a != b'."""
        a, b = self.to_dict(), other.to_dict()
        return [f"{k}: {a[k]!r} != {b[k]!r}" for k in a if a[k] != b[k]]

    def replace(self, **changes: Any) -> StudyConfig:
        return dataclasses.replace(self, **changes)


def parse_list(text: str, what: str, allowed: Sequence[str] | None = None) -> tuple[str, ...]:
    """Comma-separated names (or 'all' when `allowed` is given)."""
    if allowed is not None and text.strip() == "all":
        return tuple(allowed)
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise StudyError(f"--{what} {text!r} names nothing; give comma-separated values")
    return names
