"""Convex collision pieces for a mesh (mm): the hull when convex, else a VHACD decomposition cached on disk.

The cache lives in `$GRIPPER_STUDIO_CACHE_DIR`, else `$XDG_CACHE_HOME/gripper-studio`, else
`~/.cache/gripper-studio`, under `vhacd/<sha256 of the mesh and the parameters>.npz`. A cache that
cannot be written is skipped (the pieces are still returned); a corrupt entry is recomputed.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from studio.design import write_atomic
from studio.errors import ObjectError

#: A mesh whose volume is at least this share of its hull's volume is treated as convex.
CONVEX_VOLUME_RATIO = 0.995

#: VHACD settings (vhacdx via trimesh): enough hulls for a mug-like object, modest voxel count.
VHACD_PARAMS: dict[str, Any] = {
    "maxConvexHulls": 24,
    "resolution": 100_000,
    "minimumVolumePercentErrorAllowed": 1.0,
    "maxNumVerticesPerCH": 48,
    "asyncACD": False,  # one thread: the same mesh gives the same pieces
}
_CACHE_VERSION = "2"
_memory: dict[str, list[trimesh.Trimesh]] = {}


def cache_dir() -> Path:
    """The directory for cached decompositions (see the module docstring for the lookup order)."""
    explicit = os.environ.get("GRIPPER_STUDIO_CACHE_DIR")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "gripper-studio"


def mesh_key(mesh: trimesh.Trimesh) -> str:
    """A hash of the mesh's geometry and the decomposition parameters."""
    h = hashlib.sha256()
    h.update(_CACHE_VERSION.encode())
    h.update(repr(sorted(VHACD_PARAMS.items())).encode())
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def is_convex(mesh: trimesh.Trimesh) -> bool:
    """True when the mesh fills its convex hull (within CONVEX_VOLUME_RATIO)."""
    return bool(mesh.volume >= CONVEX_VOLUME_RATIO * mesh.convex_hull.volume)


def convex_pieces(mesh: trimesh.Trimesh, *, name: str = "mesh") -> list[trimesh.Trimesh]:
    """Convex pieces covering the mesh: its hull if convex, else a cached VHACD decomposition.

    Raises:
        ObjectError: if the decomposition fails or returns nothing (names the object).
    """
    if is_convex(mesh):
        return [mesh.convex_hull]
    key = mesh_key(mesh)
    if key in _memory:
        return list(_memory[key])
    path = cache_dir() / "vhacd" / f"{key}.npz"
    pieces = _load(path)
    if pieces is None:
        pieces = _decompose(mesh, name)
        _save(path, pieces)
    _memory[key] = pieces
    return list(pieces)


def _decompose(mesh: trimesh.Trimesh, name: str) -> list[trimesh.Trimesh]:
    try:
        parts = trimesh.decomposition.convex_decomposition(mesh, **VHACD_PARAMS)
    except Exception as exc:  # vhacdx raises plain exceptions; name the object instead
        raise ObjectError(f"{name}: convex decomposition failed: {exc}") from exc
    if isinstance(parts, dict):
        parts = [parts]
    with np.errstate(invalid="ignore", divide="ignore"):  # a flat sliver has no centre of mass
        hulls = [trimesh.convex.convex_hull(np.asarray(p["vertices"], dtype=float)) for p in parts
                 if len(p["vertices"]) >= 4]
        hulls = [h for h in hulls if h.volume > 1e-9 * mesh.volume]
    if not hulls:
        raise ObjectError(f"{name}: convex decomposition returned no pieces")
    return hulls


def _load(path: Path) -> list[trimesh.Trimesh] | None:
    try:
        with np.load(path) as data:
            count = int(data["count"])
            return [trimesh.Trimesh(vertices=data[f"v{i}"], faces=data[f"f{i}"], process=False)
                    for i in range(count)]
    except (OSError, KeyError, ValueError):
        return None


def _save(path: Path, pieces: list[trimesh.Trimesh]) -> None:
    arrays: dict[str, np.ndarray] = {"count": np.array(len(pieces))}
    for i, piece in enumerate(pieces):
        arrays[f"v{i}"] = np.asarray(piece.vertices)
        arrays[f"f{i}"] = np.asarray(piece.faces)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]
    with contextlib.suppress(OSError):  # a read-only cache only costs the recomputation next time
        write_atomic(path, buffer.getvalue())
