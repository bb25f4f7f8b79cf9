"""The interface every tendon network implements, and the registry of networks by name.

Pure numpy; no import of the design record (a network is built from any object with the
design's pulley, spring, limit and tendon fields, `FingerParameters`). Units: mm, rad, N, N·mm.
Joint 1 is the knuckle-proximal joint, joint 2 the proximal-distal joint; flexion is positive,
q = 0 is parallel to the palm normal and each joint's open stop is `q_open_rad` (the design's open
stops; negative opens past parallel). The networks' laws work on the flexion from the open stop,
θ = q - q_open, where the tendon is just taut and each spring has its preload; this base class
converts between q and θ in one place, and every public method takes and returns the angles q.

A network gives, for one finger:

* `joint_torques_nmm(f)`: joint torques from the actuator's tendon force (the paper's equal split
  at each bifurcation, eq. 7-9; for the movable pulley that split is exact);
* `tendon_travel_mm(q)`: actuator-side tendon travel that the joint angles take up;
* `branch_tensions_scalar(u, q1, q2)`: the elastic network used by the simulation: the motor has
  wound `u` mm of tendon, every tendon element is a stiff spring that cannot push, and the network
  settles at once; returns the tendon force and joint torques;
* `close(u, blocked, q_blocked)`: the quasi-static closing law with its blocked-link rule: the
  joint angles and the tendon force once `u` mm have been wound, with the given links held by
  contact (what a held link does to the other is the network's own rule).

A network registers itself under its class attribute `name` when its module is imported; the
package `studio.mechanisms` imports every network module. `network_class(name)` is the one
place a name is checked.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, replace
from typing import ClassVar, Protocol

import numpy as np

from studio.errors import DesignError


class FingerParameters(Protocol):
    """The design fields a tendon network is built from (`studio.design.GripperDesign` has them)."""

    @property
    def mechanism(self) -> str: ...
    @property
    def proximal_pulley_radius_mm(self) -> float: ...
    @property
    def distal_pulley_radius_mm(self) -> float: ...
    @property
    def proximal_spring_nmm_per_rad(self) -> float: ...
    @property
    def distal_spring_nmm_per_rad(self) -> float: ...
    @property
    def proximal_spring_preload_deg(self) -> float: ...
    @property
    def distal_spring_preload_deg(self) -> float: ...
    @property
    def joint_limits_rad(self) -> tuple[float, float]: ...
    @property
    def open_stops_rad(self) -> tuple[float, float]: ...
    @property
    def coupled_pass_radius_mm(self) -> float: ...
    @property
    def spring_tendon_stiffness_n_per_mm(self) -> float: ...
    @property
    def tendon_stiffness_n_per_mm(self) -> float: ...


#: name -> network class, in the order the network modules are imported.
_REGISTRY: dict[str, type[FingerMechanism]] = {}


def network_names() -> tuple[str, ...]:
    """The registered network names."""
    return tuple(_REGISTRY)


def network_class(name: str) -> type[FingerMechanism]:
    """The network registered as `name`, or DesignError naming the value and the allowed names."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise DesignError(f"mechanism={name!r} is not allowed; choose one of: {', '.join(_REGISTRY)}",
                          "mechanism") from None


def mechanism_name(design: FingerParameters, mechanism: str | None = None) -> str:
    """The network name to use, `mechanism` or else the design's, checked (see `network_class`)."""
    return network_class(mechanism or design.mechanism).name


def bifurcation_forces(f_n: float, num_joints: int) -> np.ndarray:
    """Paper eq. 7: the tendon force in each branch at the j-th bifurcation, f / 2^j (j = 1..n)."""
    return f_n / 2.0 ** np.arange(1, num_joints + 1)


@dataclass(frozen=True)
class ClosingState:
    """Quasi-static state of one finger after `travel_mm` of tendon has been wound."""

    travel_mm: float
    q_rad: tuple[float, float]
    tendon_force_n: float
    at_limit: tuple[bool, bool]
    stalled: bool  # the travel cannot be taken up: the finger is stopped (tendon force unbounded)


@dataclass(frozen=True)
class FingerMechanism(ABC):
    """The tendon network, springs and limits of one finger (both fingers are identical).

    `FingerMechanism.from_design(design, name)` builds the network registered as `name` (the
    design's by default); each network is a subclass in its own module of `studio.mechanisms`.
    """

    name: ClassVar[str]
    #: whether the network's second branch passes over the proximal joint at `r12_mm` (eq. 4)
    uses_pass_radius: ClassVar[bool] = False

    r1_mm: float
    r2_mm: float
    r12_mm: float  # pass-over radius of the second branch at the proximal joint (eq. 4)
    k_nmm_per_rad: tuple[float, float]
    preload_rad: tuple[float, float]
    q_max_rad: tuple[float, float]
    spring_tendon_n_per_mm: float
    tendon_stiffness_n_per_mm: float
    q_open_rad: tuple[float, float] = (0.0, 0.0)  # the open stops (q_max_rad are the flexion stops)

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if "name" in cls.__dict__:
            _REGISTRY[cls.name] = cls

    @classmethod
    def from_design(cls, design: FingerParameters, mechanism: str | None = None) -> FingerMechanism:
        """The network named `mechanism` (default: the design's) with the design's parameters."""
        return network_class(mechanism or design.mechanism).of_design(design)

    @classmethod
    def of_design(cls, design: FingerParameters) -> FingerMechanism:
        """This network with the design's pulleys, springs, limits and tendon."""
        p1 = math.radians(design.proximal_spring_preload_deg)
        p2 = math.radians(design.distal_spring_preload_deg)
        k = (design.proximal_spring_nmm_per_rad, design.distal_spring_nmm_per_rad)
        r = (design.proximal_pulley_radius_mm, design.distal_pulley_radius_mm)
        qmax = design.joint_limits_rad
        qopen = design.open_stops_rad
        flex = (qmax[0] - qopen[0], qmax[1] - qopen[1])
        return cls(
            r1_mm=r[0], r2_mm=r[1], r12_mm=design.coupled_pass_radius_mm if cls.uses_pass_radius else 0.0,
            k_nmm_per_rad=k, preload_rad=(p1, cls._distal_preload_rad(r, k, p1, p2, flex)), q_max_rad=qmax,
            spring_tendon_n_per_mm=design.spring_tendon_stiffness_n_per_mm,
            tendon_stiffness_n_per_mm=design.tendon_stiffness_n_per_mm, q_open_rad=qopen,
        )

    @classmethod
    def _distal_preload_rad(cls, r: tuple[float, float], k: tuple[float, float], p1: float, p2: float,
                            range_rad: tuple[float, float]) -> float:
        """The distal spring's preload: the design's, unless the network needs more (`range_rad`: θ at the stops)."""
        return p2

    @property
    def range_rad(self) -> tuple[float, float]:
        """Flexion range θ of each joint, from its open stop to its flexion stop."""
        return (self.q_max_rad[0] - self.q_open_rad[0], self.q_max_rad[1] - self.q_open_rad[1])

    def theta(self, q1: float, q2: float) -> tuple[float, float]:
        """Flexion from the open stops, θ = q - q_open."""
        return q1 - self.q_open_rad[0], q2 - self.q_open_rad[1]

    # ---------------------------------------------------------------- statics

    @abstractmethod
    def joint_torques_nmm(self, f_n: float) -> np.ndarray:
        """Joint torques from actuator tendon force f with the paper's split (eq. 7-9)."""

    def spring_torques_nmm(self, q_rad: np.ndarray) -> np.ndarray:
        """Return-spring torques k_j (q_j - open_j + preload_j) (opening, so subtract from the tendon's)."""
        k = np.asarray(self.k_nmm_per_rad)
        return k * (np.asarray(q_rad, dtype=float) - np.asarray(self.q_open_rad) + np.asarray(self.preload_rad))

    def tendon_travel_mm(self, q_rad: np.ndarray) -> float:
        """Actuator-side travel the joint angles take up from the open stops (inextensible tendons)."""
        return self._travel(*self.theta(float(q_rad[0]), float(q_rad[1])))

    @abstractmethod
    def _travel(self, t1: float, t2: float) -> float:
        """Tendon travel at flexions θ = (t1, t2) from the open stops."""

    def free_closing_ratio(self) -> float:
        """dq2/dq1 while both links close freely (quasi-static, from 0 to the first stop).

        Measured on the closing law; a network with a closed form overrides it.
        """
        u_end = self.full_closing_travel_mm()
        s0 = self.close(0.02 * u_end)
        s1 = self.close(0.35 * u_end)
        dq1 = s1.q_rad[0] - s0.q_rad[0]
        dq2 = s1.q_rad[1] - s0.q_rad[1]
        return math.inf if abs(dq1) < 1e-12 else dq2 / dq1

    # ---------------------------------------------------------------- dynamics (simulation)

    def branch_tensions(self, u_mm: float, q_rad: np.ndarray) -> tuple[float, np.ndarray]:
        """Elastic tendon network: tendon force at the motor [N] and joint torques [N·mm].

        `u_mm` is the tendon length the motor has wound. Every element is a linear spring that goes
        slack instead of pushing; the floating pulley and the knot are massless and settle at once.
        """
        f, tau1, tau2 = self.branch_tensions_scalar(float(u_mm), float(q_rad[0]), float(q_rad[1]))
        return f, np.array([tau1, tau2])

    def branch_tensions_scalar(self, u_mm: float, q1: float, q2: float) -> tuple[float, float, float]:
        """`branch_tensions` on plain floats, (f_n, tau1_nmm, tau2_nmm): the simulation calls it every step."""
        return self._tensions(u_mm, q1 - self.q_open_rad[0], q2 - self.q_open_rad[1])

    @abstractmethod
    def _tensions(self, u_mm: float, t1: float, t2: float) -> tuple[float, float, float]:
        """`branch_tensions_scalar` at flexions θ = (t1, t2) from the open stops."""

    # ---------------------------------------------------------------- quasi-static closing law

    def close(
        self,
        travel_mm: float,
        blocked: tuple[bool, bool] = (False, False),
        q_blocked: tuple[float, float] = (0.0, 0.0),
    ) -> ClosingState:
        """Joint angles after `travel_mm` of tendon, with links held by contact where `blocked`.

        A blocked link keeps its angle (the contact takes the extra torque). Returns `stalled` when
        the travel cannot be taken up: then the angles are the last reachable ones. Angles in and
        out are joint angles q; the networks' laws work on θ = q - q_open.
        """
        st = self._close(max(float(travel_mm), 0.0), blocked, self.theta(float(q_blocked[0]), float(q_blocked[1])))
        if self.q_open_rad == (0.0, 0.0):
            return st
        o1, o2 = self.q_open_rad
        return replace(st, q_rad=(st.q_rad[0] + o1, st.q_rad[1] + o2))

    @abstractmethod
    def _close(self, u: float, blocked: tuple[bool, bool], t_blocked: tuple[float, float]) -> ClosingState:
        """The closing law at travel u >= 0 on flexions θ in [0, range_rad] (see `close`)."""

    def full_closing_travel_mm(self) -> float:
        """Travel that brings the free finger to its stops (or to where it can go no further)."""
        return self._travel(*self.range_rad)


def flags(mask: np.ndarray) -> tuple[bool, bool]:
    """A (2,) boolean array as a pair of bools."""
    return (bool(mask[0]), bool(mask[1]))
