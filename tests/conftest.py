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


@pytest.fixture()
def app(tmp_path):
    """A real studio server on a free loopback port (a module may override it, e.g. module-scoped)."""
    from studio.server.app import StudioApp

    a = StudioApp(port=0, designs_dir=tmp_path / "designs", settle_s=0.15)
    yield a
    a.stop()


@pytest.fixture()
def client(app):
    """A headless websocket client of `app`, with its access token."""
    from viser_client import HeadlessClient

    c = HeadlessClient(app.port, token=app.token)
    yield c
    c.close()


@pytest.fixture(scope="module")
def dask_cluster():
    """A two-worker Dask LocalCluster (processes, one thread each) for the tests of one module."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=40)
    try:
        yield cluster
    finally:
        cluster.close()
