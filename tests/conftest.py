"""Shared test fixtures."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _designs_dir_in_tmp(tmp_path_factory, monkeypatch):
    """No test writes designs into the user's data folder."""
    monkeypatch.setenv("GRIPPER_STUDIO_DESIGNS_DIR", str(tmp_path_factory.mktemp("designs")))
