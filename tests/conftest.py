"""Shared test fixtures."""

from __future__ import annotations

import os
import tempfile

import pytest

# The simulator's URDF cache: one folder per test run (and per xdist worker), not the user's cache.
os.environ["GRIPPER_STUDIO_CACHE_DIR"] = tempfile.mkdtemp(prefix="gripper_studio_test_cache_")


@pytest.fixture(autouse=True)
def _designs_dir_in_tmp(tmp_path_factory, monkeypatch):
    """No test writes designs or objects into the user's data folder."""
    monkeypatch.setenv("GRIPPER_STUDIO_DESIGNS_DIR", str(tmp_path_factory.mktemp("designs")))
    monkeypatch.setenv("GRIPPER_STUDIO_OBJECTS_DIR", str(tmp_path_factory.mktemp("objects")))
