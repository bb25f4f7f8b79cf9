"""The estimator's parameters as firmware files: the C header carries the JSON's numbers."""

from __future__ import annotations

import json
import re

import pytest

from studio.design import GripperDesign
from studio.firmware import firmware_files


def _header_values(text: str) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for name, value in re.findall(r"^#define GS_(\w+) (\S+)$", text, flags=re.M):
        if not name.endswith("_H"):
            out[name] = [float(value.rstrip("f"))]
    for name, items in re.findall(r"^static const float GS_(\w+)\[\d\] = \{(.*)\};$", text, flags=re.M):
        out[name] = [float(v.strip().rstrip("f")) for v in items.split(",")]
    return out


def test_the_c_header_has_every_json_parameter_with_the_same_value_as_valid_float_literals():
    files = firmware_files(GripperDesign())
    params = json.loads(files["grasp_estimator.json"])
    header = files["grasp_estimator.h"].decode()
    values = _header_values(header)
    for key, value in params.items():
        if key in ("fingers", "mechanism"):
            continue
        expected = value if isinstance(value, list) else [value]
        assert values[key.upper()] == pytest.approx(expected, rel=1e-7), key
    assert values["PALM_WIDTH_MM"] == [GripperDesign().palm_width_mm]
    for literal in re.findall(r"(-?[\d.e+-]+)f\b", header):
        assert "." in literal or "e" in literal, literal  # C needs 20.0f, not 20f


def test_the_firmware_thresholds_follow_the_designs_sensor():
    quiet = _header_values(firmware_files(GripperDesign())["grasp_estimator.h"].decode())
    noisy = _header_values(firmware_files(GripperDesign(sensor_noise_deg=1.0))["grasp_estimator.h"].decode())
    assert noisy["STILL_BAND_RAD"][0] > 5 * quiet["STILL_BAND_RAD"][0]
