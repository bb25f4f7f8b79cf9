"""Sequential closing: one tendon over both pulleys, the distal waiting for the proximal.

tau_j = r_j f. The distal spring's preload is raised so that the distal only starts once the
force that closes a free proximal to its stop is exceeded, i.e. once the proximal is blocked.
"""

from __future__ import annotations

from studio.mechanisms.differential import DifferentialNetwork

#: Sequential closing needs the distal to wait until the proximal is blocked; its spring preload
#: torque is raised to this multiple of the tendon force that closes a free proximal to its stop.
SEQUENTIAL_PRELOAD_MARGIN_RATIO = 1.1


class Sequential(DifferentialNetwork):
    name = "sequential"
    share = 1.0

    @classmethod
    def _distal_preload_rad(cls, r: tuple[float, float], k: tuple[float, float], p1: float, p2: float,
                            range_rad: tuple[float, float]) -> float:
        f_prox_full = k[0] * (range_rad[0] + p1) / r[0]
        return max(p2, SEQUENTIAL_PRELOAD_MARGIN_RATIO * r[1] * f_prox_full / k[1])
