"""The studio's one JSON encoding of numpy values: `json.dumps(data, default=json_default)`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def json_default(obj: Any) -> Any:
    """What `json.dumps` cannot encode by itself: numpy scalars and arrays as Python numbers and
    lists, sets as sorted lists (so digests are stable), anything else as its `str`."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, set | frozenset):
        return sorted(obj, key=repr)
    return str(obj)


def finite_or_none(x: Any) -> Any:
    """`x` with every non-finite float (NaN, ±inf), also inside dicts, lists and tuples, as None: strict JSON."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: finite_or_none(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [finite_or_none(v) for v in x]
    return x
