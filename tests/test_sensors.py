"""Hall-effect joint encoders: resolution, noise, rate, seeding."""

from __future__ import annotations

import math

import numpy as np

from studio.design import GripperDesign
from studio.sensors import HallEncoder


def test_noiseless_readings_are_within_half_a_count_of_the_angle():
    enc = HallEncoder(12, 0.0, 200.0)
    t = np.linspace(0, 1, 1001)
    q = np.stack([np.sin(t), 0.5 * t], axis=1)
    ts, r = enc.read(t, q)
    assert enc.lsb_rad == 2 * math.pi / 4096
    assert len(ts) == 201
    idx = np.searchsorted(t, ts + 1e-12, side="right") - 1
    assert np.abs(r - q[idx]).max() <= enc.lsb_rad / 2 + 1e-12
    assert np.allclose(r / enc.lsb_rad, np.round(r / enc.lsb_rad))


def test_fewer_bits_give_coarser_readings():
    t = np.linspace(0, 1, 500)
    q = np.linspace(0, 1, 500)
    errors = {}
    for bits in (8, 14):
        ts, r = HallEncoder(bits, 0.0, 100.0).read(t, q)
        idx = np.searchsorted(t, ts + 1e-12, side="right") - 1
        errors[bits] = np.abs(r - q[idx]).max()
    assert errors[8] > 10 * errors[14]


def test_noise_is_seeded_and_has_the_set_spread():
    enc = HallEncoder.from_design(GripperDesign(sensor_noise_deg=0.5, sensor_resolution_bits=16))
    t = np.linspace(0, 10, 10001)
    q = np.zeros_like(t)
    _, a = enc.read(t, q, seed=3)
    _, b = enc.read(t, q, seed=3)
    _, c = enc.read(t, q, seed=4)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.std(a) == np.float64(np.std(a)) and abs(np.std(a) - math.radians(0.5)) < 0.1 * math.radians(0.5)


def test_counts_wrap_every_turn():
    enc = HallEncoder(12, 0.0, 100.0)
    assert enc.counts(np.array([0.0, 2 * math.pi, math.pi]))[:2].tolist() == [0, 0]
    assert enc.counts(np.array([math.pi]))[0] == 2048
