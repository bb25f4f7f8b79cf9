"""Shared test fixtures."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _designs_dir_in_tmp(tmp_path_factory, monkeypatch):
    """No test writes designs into the user's data folder."""
    monkeypatch.setenv("GRIPPER_STUDIO_DESIGNS_DIR", str(tmp_path_factory.mktemp("designs")))


@pytest.fixture
def fifo_reader():
    """`read(fifo, load)`: the exception `load(fifo)` raises, failing the test if `load` blocks on the FIFO
    (it is then unblocked by opening the FIFO's write end, so the test run can go on)."""
    import threading

    def read(fifo, load):
        result: list[BaseException | None] = []

        def run() -> None:
            try:
                load(fifo)
                result.append(None)
            except BaseException as exc:  # noqa: BLE001 - handed to the test's thread
                result.append(exc)

        worker = threading.Thread(target=run, daemon=True)
        worker.start()
        worker.join(timeout=60)
        if worker.is_alive():
            with open(fifo, "w"):
                pass
            pytest.fail("reading a FIFO blocked")
        return result[0]

    return read
