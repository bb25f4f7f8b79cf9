"""A GLB that instances a mesh many times is refused from its header, before anything is expanded."""

from __future__ import annotations

import json
import struct
import tracemalloc

import numpy as np
import pytest
import trimesh

from objects.glb import census
from objects.importer import import_mesh
from studio.errors import ObjectError


def _glb(mesh: trimesh.Trimesh, copies: int, extra: dict | None = None) -> bytes:
    """A GLB with one mesh placed by `copies` nodes (children of one root), written by hand."""
    positions = np.asarray(mesh.vertices, dtype=np.float32).tobytes()
    indices = np.asarray(mesh.faces, dtype=np.uint32).tobytes()
    binary = positions + indices
    lo, hi = mesh.vertices.min(axis=0).tolist(), mesh.vertices.max(axis=0).tolist()
    header = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"children": list(range(1, copies + 1))}]
                 + [{"mesh": 0, "translation": [float(i % 7), float(i // 7 % 7), float(i // 49)]}
                    for i in range(copies)],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "mode": 4}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(mesh.vertices), "type": "VEC3",
             "min": lo, "max": hi},
            {"bufferView": 1, "componentType": 5125, "count": 3 * len(mesh.faces), "type": "SCALAR"},
        ],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(positions)},
                        {"buffer": 0, "byteOffset": len(positions), "byteLength": len(indices)}],
        "buffers": [{"byteLength": len(binary)}],
        **(extra or {}),
    }
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def test_a_small_glb_instancing_a_sphere_4000_times_is_refused_with_its_figures_and_bounded_memory():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=30.0)
    assert len(sphere.faces) == 5120
    bomb = _glb(sphere, 4000)
    assert len(bomb) < 400_000
    tracemalloc.start()
    try:
        with pytest.raises(ObjectError) as info:
            import_mesh(bomb, filename="bomb.glb")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    message = str(info.value)
    assert message.startswith("bomb.glb: 20480000 triangles is more than the limit of 200000")
    assert "before loading" in message and "4,000 of 4,001 nodes" in message
    # the flattened scene would be 20 M triangles (about 0.7 GB as float64 vertices and int64 faces)
    assert peak < 20 * 1024 * 1024, f"the refusal allocated {peak / 1e6:.1f} MB"


def test_a_glb_placing_its_mesh_a_few_times_imports_every_copy():
    box = trimesh.creation.box((20.0, 20.0, 20.0))
    result = import_mesh(_glb(box, 3), filename="three.glb")
    assert len(result.object.mesh.faces) == 3 * 12
    assert census(_glb(box, 3)).triangles == 36


def test_a_glb_whose_node_has_two_parents_or_a_dangling_index_is_refused():
    box = trimesh.creation.box((20.0, 20.0, 20.0))
    shared = _glb(box, 2, {"nodes": [{"children": [1, 2]}, {"children": [2]}, {"mesh": 0}]})
    with pytest.raises(ObjectError, match="node 2 has more than one parent"):
        import_mesh(shared, filename="shared.glb")
    dangling = _glb(box, 1, {"nodes": [{"mesh": 5}]})
    with pytest.raises(ObjectError, match=r"nodes\[0\].mesh = '5' is not an index below 1"):
        import_mesh(dangling, filename="dangling.glb")


def test_a_glb_whose_accessors_decode_to_gigabytes_is_refused():
    box = trimesh.creation.box((20.0, 20.0, 20.0))
    # an accessor without a bufferView decodes to zeros: a loader allocates all of them
    zeros = {"accessors": [
        {"bufferView": 0, "componentType": 5126, "count": 8, "type": "VEC3", "min": [-10] * 3, "max": [10] * 3},
        {"bufferView": 1, "componentType": 5125, "count": 36, "type": "SCALAR"},
        {"componentType": 5126, "count": 400_000_000, "type": "MAT4"}]}
    with pytest.raises(ObjectError, match="25600000240 bytes decoded is more than the limit of 64000000"):
        import_mesh(_glb(box, 1, zeros), filename="zeros.glb")
