"""The tendon networks of the four mechanisms, one module each, registered by name.

`FingerMechanism.from_design(design, name)` builds one; `network_class(name)` checks a name
(DesignError with the list of names); `MECHANISMS` is the tuple of names in registry order.
Adding a network is one new module here with a `FingerMechanism` subclass that sets `name`,
imported below.
"""

# isort: off
# the networks register themselves as their modules are imported: this order is MECHANISMS' order
from studio.mechanisms import movable_pulley
from studio.mechanisms import sequential
from studio.mechanisms import coupled
from studio.mechanisms import spring_tendon
# isort: on
from studio.mechanisms.base import (
    ClosingState,
    FingerMechanism,
    FingerParameters,
    bifurcation_forces,
    mechanism_name,
    network_class,
    network_names,
)
from studio.mechanisms.coupled import Coupled, coupled_ratio
from studio.mechanisms.movable_pulley import MovablePulley, free_closing_ratio_movable_pulley
from studio.mechanisms.sequential import SEQUENTIAL_PRELOAD_MARGIN_RATIO, Sequential
from studio.mechanisms.spring_tendon import SpringTendon

#: The registered network names, in the order the paper presents them.
MECHANISMS: tuple[str, ...] = network_names()

__all__ = [
    "MECHANISMS", "SEQUENTIAL_PRELOAD_MARGIN_RATIO", "ClosingState", "Coupled", "FingerMechanism",
    "FingerParameters", "MovablePulley", "Sequential", "SpringTendon", "bifurcation_forces", "coupled",
    "coupled_ratio", "free_closing_ratio_movable_pulley", "mechanism_name", "movable_pulley", "network_class",
    "network_names", "sequential", "spring_tendon",
]
