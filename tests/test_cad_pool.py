"""Parts built in a CadPool's worker processes are the parts `cad.part.build_part` makes here."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cad.part import PART_NAMES, Part, build_part, clear_cache, part_is_built, parts_to_build
from studio.cad_pool import CadPool
from studio.design import GripperDesign
from studio.engine import EngineError
from studio.session import Session


@pytest.fixture(scope="module")
def pool():
    p = CadPool(1)
    yield p
    p.close()


def test_a_part_survives_the_trip_between_processes_exactly():
    part = build_part(GripperDesign(), "proximal", "draft")
    back = Part.from_wire(part.to_wire())
    assert np.array_equal(back.mesh.vertices, part.mesh.vertices) and np.array_equal(back.mesh.faces, part.mesh.faces)
    assert back.solid is None  # not rebuilt until asked: a part shown while a slider moves never needs it
    # the solid is rebuilt from the mesh's float32 vertices: its volume agrees to float32 precision
    assert back.manifold.volume() == pytest.approx(part.manifold.volume(), rel=1e-6)
    assert back.volume_mm3 == part.volume_mm3
    assert back.manifold.genus() == part.genus and back.dims == part.dims
    assert np.array_equal(back.link_T_print, part.link_T_print)


def test_the_pool_builds_what_the_cache_lacks_and_the_same_parts(pool):
    design = dataclasses.replace(GripperDesign(), proximal_length_mm=63.7, distal_length_mm=31.9)
    clear_cache()
    assert parts_to_build(design, "draft") == list(PART_NAMES)
    remote = pool.build_parts(design, "draft")
    assert all(part_is_built(design, n, "draft") for n in PART_NAMES)
    clear_cache()
    local = {n: build_part(design, n, "draft") for n in PART_NAMES}
    for n in PART_NAMES:
        assert np.array_equal(remote[n].mesh.vertices, local[n].mesh.vertices), n
        assert remote[n].volume_mm3 == pytest.approx(local[n].volume_mm3, rel=1e-12), n


def test_a_session_with_a_pool_builds_one_part_at_a_time_there(pool):
    session = Session(dataclasses.replace(GripperDesign(), proximal_length_mm=52.3), autosave=False, cad_pool=pool)
    clear_cache()
    built = []
    while (name := session.build_next_part("print")) is not None:
        built.append(name)
    assert built == list(PART_NAMES)
    assert session.parts("print")["proximal"] is session.cad_parts("print")["proximal"].mesh  # from the cache now


def test_a_pool_needs_a_process():
    with pytest.raises(EngineError, match="cad processes = 0"):
        CadPool(0)


def test_a_studio_with_cad_processes_rebuilds_and_settles_through_them(tmp_path):
    from viser_client import HeadlessClient

    from studio.design import FIELD_SPECS
    from studio.server.app import StudioApp
    from studio.server.panels import panel_label

    app = StudioApp(port=0, designs_dir=tmp_path, settle_s=0.1, cad_processes=1)
    client = HeadlessClient(app.port, token=app.token)
    try:
        tab = app.wait_for_tabs(1)[0]
        assert tab.session.cad_pool is app.cad_pool
        tab.worker.wait_idle()
        clear_cache()
        client.set_value(panel_label(FIELD_SPECS["proximal_length_mm"]), 57.3)
        client.wait_for(lambda: tab.stats.settled_design is not None
                        and tab.stats.settled_design.proximal_length_mm == 57.3, timeout=120)
        design = tab.session.design
        assert all(part_is_built(design, n, r) for n in PART_NAMES for r in ("draft", "print"))
    finally:
        client.close()
        app.stop()

