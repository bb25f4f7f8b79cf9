"""The one cache policy: a bounded least-recently-used map."""

from __future__ import annotations

import pytest

from studio.cache import BoundedCache


def test_a_full_cache_drops_the_least_recently_used_entry():
    cache: BoundedCache[str, int] = BoundedCache(2)
    cache.put("a", 1)
    cache.put("b", 2)
    assert cache.get("a") == 1  # "a" is now the most recent
    cache.put("c", 3)
    assert "b" not in cache and cache.get("a") == 1 and cache.get("c") == 3
    assert len(cache) == 2


def test_get_or_make_makes_a_value_once_per_key_while_it_stays_cached():
    cache: BoundedCache[int, list[int]] = BoundedCache(4)
    made: list[int] = []

    def make(k: int) -> list[int]:
        made.append(k)
        return [k]

    first = cache.get_or_make(1, lambda: make(1))
    assert cache.get_or_make(1, lambda: make(1)) is first
    assert made == [1]
    assert cache.latest() is first


def test_the_bound_must_be_positive_and_clear_empties_it():
    with pytest.raises(ValueError, match="maxsize"):
        BoundedCache(0)
    cache: BoundedCache[int, int] = BoundedCache(1)
    cache.put(1, 1)
    cache.clear()
    assert len(cache) == 0 and cache.latest() is None
