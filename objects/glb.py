"""What a GLB file will expand to, read from its own JSON header before any mesh is built.

A GLB is a small JSON scene description plus one binary chunk. Its node tree may place one mesh
many times (instancing), so a file of a few hundred KB can describe tens of millions of triangles;
a loader that flattens the scene first allocates all of them. `census` adds up what the header
declares, the triangles and vertices of every node's mesh (each node once: glTF node trees are
strict trees), the nodes, the buffers and the bytes every accessor decodes to, without touching
the binary chunk. The importer refuses a file whose figures are over its limits.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import Any

#: glTF accessor component types -> bytes, and accessor types -> components.
COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
#: Primitive modes: 4 triangles (the default), 5 strip, 6 fan; 0-3 are points and lines (no triangles).
TRIANGLES, STRIP, FAN = 4, 5, 6


class GlbHeaderError(ValueError):
    """The GLB container or its JSON header is malformed (the message says where)."""


@dataclass(frozen=True)
class GlbCensus:
    """The figures a GLB's header declares.

    Attributes:
        triangles: over every node that places a mesh, plus meshes no node places.
        vertices: the same, counting each primitive's POSITION accessor.
        nodes: nodes in the file.
        placements: nodes that place a mesh (one mesh placed by 4,000 nodes is built 4,000 times).
        meshes: meshes in the file.
        buffer_bytes: the declared buffer lengths.
        decoded_bytes: what all accessors decode to (a loader builds every one).
    """

    triangles: int
    vertices: int
    nodes: int
    placements: int
    meshes: int
    buffer_bytes: int
    decoded_bytes: int

    def describe(self) -> str:
        return (f"{self.triangles:,} triangles and {self.vertices:,} vertices ({self.meshes:,} mesh(es) placed "
                f"by {self.placements:,} of {self.nodes:,} nodes), {_size(self.buffer_bytes)} of buffers "
                f"decoding to {_size(self.decoded_bytes)}")


def census(data: bytes) -> GlbCensus:
    """Count what a GLB declares, from its JSON chunk only.

    Raises:
        GlbHeaderError: not a GLB 2.0 container, malformed JSON, or a header whose references,
            counts or node tree are inconsistent (a node with two parents, an index out of range).
    """
    header = _json_chunk(data)
    meshes, nodes = _list(header, "meshes"), _list(header, "nodes")
    accessors = _list(header, "accessors")
    per_mesh = [_mesh_counts(mesh, accessors, i) for i, mesh in enumerate(meshes)]
    placed: set[int] = set()
    parents: dict[int, int] = {}
    triangles = vertices = placements = 0
    for i, node in enumerate(nodes):
        if not isinstance(node, dict):
            raise GlbHeaderError(f"nodes[{i}] is not an object")
        for child in _list(node, "children"):
            child = _index(child, len(nodes), f"nodes[{i}].children")
            if child in parents or child == i:
                raise GlbHeaderError(f"node {child} has more than one parent (glTF node trees are strict trees)")
            parents[child] = i
        if "mesh" in node:
            m = _index(node["mesh"], len(meshes), f"nodes[{i}].mesh")
            placed.add(m)
            placements += 1
            triangles += per_mesh[m][0]
            vertices += per_mesh[m][1]
    for m, (t, v) in enumerate(per_mesh):
        if m not in placed:
            triangles += t
            vertices += v
    buffer_bytes = sum(_count(b, "byteLength", f"buffers[{i}]") for i, b in enumerate(_list(header, "buffers")))
    decoded = sum(_accessor_bytes(a, i) for i, a in enumerate(accessors))
    return GlbCensus(triangles=triangles, vertices=vertices, nodes=len(nodes), placements=placements,
                     meshes=len(meshes), buffer_bytes=buffer_bytes, decoded_bytes=decoded)


def _json_chunk(data: bytes) -> dict[str, Any]:
    if len(data) < 20 or data[:4] != b"glTF":
        raise GlbHeaderError("not a GLB container (it must start with 'glTF')")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise GlbHeaderError(f"GLB version {version}; only version 2 is read")
    chunk_length, chunk_type = struct.unpack_from("<I4s", data, 12)
    if chunk_type != b"JSON" or 20 + chunk_length > len(data):
        raise GlbHeaderError(f"the first chunk must be JSON within the file ({chunk_length} bytes declared, "
                             f"{len(data) - 20} present)")
    try:
        header = json.loads(data[20:20 + chunk_length])
    except (ValueError, RecursionError) as exc:
        raise GlbHeaderError(f"the JSON chunk is not valid JSON ({type(exc).__name__})") from None
    if not isinstance(header, dict):
        raise GlbHeaderError("the JSON chunk is not an object")
    return header


def _mesh_counts(mesh: Any, accessors: list[Any], index: int) -> tuple[int, int]:
    triangles = vertices = 0
    for j, prim in enumerate(_list(mesh, "primitives")):
        where = f"meshes[{index}].primitives[{j}]"
        attributes = prim.get("attributes") if isinstance(prim, dict) else None
        if not isinstance(attributes, dict) or "POSITION" not in attributes:
            raise GlbHeaderError(f"{where} has no POSITION attribute")
        n_vertices = _accessor_count(accessors, attributes["POSITION"], where)
        n_corners = _accessor_count(accessors, prim["indices"], where) if "indices" in prim else n_vertices
        mode = prim.get("mode", TRIANGLES)
        if mode == TRIANGLES:
            triangles += n_corners // 3
        elif mode in (STRIP, FAN):
            triangles += max(n_corners - 2, 0)
        vertices += n_vertices
    return triangles, vertices


def _accessor_count(accessors: list[Any], ref: Any, where: str) -> int:
    accessor = accessors[_index(ref, len(accessors), f"{where} accessor")]
    return _count(accessor, "count", where)


def _accessor_bytes(accessor: Any, index: int) -> int:
    count = _count(accessor, "count", f"accessors[{index}]")
    size = COMPONENT_BYTES.get(accessor.get("componentType"), 4) * TYPE_COMPONENTS.get(accessor.get("type"), 16)
    return count * size


def _list(obj: Any, key: str) -> list[Any]:
    value = obj.get(key, []) if isinstance(obj, dict) else []
    if not isinstance(value, list):
        raise GlbHeaderError(f"'{key}' is not a list")
    return value


def _index(value: Any, length: int, where: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < length:
        raise GlbHeaderError(f"{where} = {str(value)[:20]!r} is not an index below {length}")
    return value


def _count(obj: Any, key: str, where: str) -> int:
    value = obj.get(key) if isinstance(obj, dict) else None
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise GlbHeaderError(f"{where}.{key} = {str(value)[:20]!r} is not a count")
    return value


def _size(n: int) -> str:
    if n >= 1e9:
        return f"{n / 1e9:,.1f} GB"
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.0f} KB" if n >= 1e4 else f"{n:,} bytes"
