"""The studio's one JSON encoding of numpy values: `json.dumps(data, default=json_default)`."""

from __future__ import annotations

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
