"""Hall-effect absolute joint encoders: a diametral magnet on the joint shaft, the IC on a PCB.

Turns a joint-angle time series (rad, s) into the readings the ICs would give: sampled at the
sensor rate (zero-order hold of the latest reading in between), with Gaussian noise and
quantised to the resolution in bits over one turn. Seeded, so the same seed gives the same
readings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from studio.design import GripperDesign


@dataclass(frozen=True)
class HallEncoder:
    resolution_bits: int
    noise_rad: float
    rate_hz: float

    @classmethod
    def from_design(cls, design: GripperDesign) -> HallEncoder:
        return cls(design.sensor_resolution_bits, math.radians(design.sensor_noise_deg), design.sensor_rate_hz)

    @property
    def lsb_rad(self) -> float:
        """One count of the encoder: a full turn over 2^bits."""
        return 2 * math.pi / (1 << self.resolution_bits)

    def counts(self, angle_rad: np.ndarray) -> np.ndarray:
        """Raw counts (0 .. 2^bits - 1) of noiseless angles (absolute, wrap every turn)."""
        n = 1 << self.resolution_bits
        return np.mod(np.floor(np.asarray(angle_rad) / self.lsb_rad + 0.5), n).astype(np.int64)

    def read(self, t_s: np.ndarray, q_rad: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Readings for angle samples `q_rad` (shape (T,) or (T, J)) at times `t_s` (T,).

        Returns (sample_times_s, readings_rad) with one reading per sensor period; each reading is the
        angle at the latest simulation time not after the sample instant, plus noise, quantised.
        """
        t = np.asarray(t_s, dtype=float)
        q = np.asarray(q_rad, dtype=float)
        if t.ndim != 1 or q.shape[0] != t.shape[0]:
            raise ValueError(f"t_s has {t.shape}, q_rad {q.shape}: need one angle row per time")
        if t.size == 0:
            return t.copy(), q.copy()
        period = 1.0 / self.rate_hz
        sample_t = np.arange(t[0], t[-1] + 1e-12, period)
        idx = np.clip(np.searchsorted(t, sample_t + 1e-12, side="right") - 1, 0, t.size - 1)
        rng = np.random.default_rng(seed)
        noisy = q[idx] + rng.normal(0.0, self.noise_rad, size=q[idx].shape) if self.noise_rad > 0 else q[idx]
        quantised = np.floor(noisy / self.lsb_rad + 0.5) * self.lsb_rad
        return sample_t, quantised

    def hold(self, t_s: np.ndarray, q_rad: np.ndarray, seed: int = 0) -> np.ndarray:
        """Readings resampled at every simulation time (what a logger polling the ICs would show)."""
        sample_t, readings = self.read(t_s, q_rad, seed)
        idx = np.clip(np.searchsorted(sample_t, np.asarray(t_s) + 1e-12, side="right") - 1, 0, len(sample_t) - 1)
        return readings[idx]
