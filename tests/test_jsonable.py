"""The one JSON encoding of numpy values."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from studio.jsonable import json_default


def test_numpy_scalars_arrays_sets_and_paths_encode_as_plain_json():
    data = {"f": np.float64(1.5), "i": np.int32(3), "b": np.bool_(True), "a": np.arange(3),
            "s": {3, 1, 2}, "p": Path("x/y")}
    assert json.loads(json.dumps(data, default=json_default)) == {
        "f": 1.5, "i": 3, "b": True, "a": [0, 1, 2], "s": [1, 2, 3], "p": "x/y"}
