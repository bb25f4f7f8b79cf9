"""CadPool: the printed parts built in worker processes, so that many tabs' rebuilds use every core.

manifold3d keeps Python's interpreter lock while it computes a solid, so the studio's tabs, each
on its own thread, rebuild one at a time however many cores there are. A CadPool sends each part
that the cache does not hold to a worker process (`studio.pipe_workers.PipeWorkers`), gets
it back as plain arrays (`cad.part.PartWire`), rebuilds its solid from the mesh and puts it into
the same cache `cad.part.build_part` uses. Every part has the mesh, volume and dimensions
`build_part` would have made; its solid, rebuilt from the mesh's float32 vertices, agrees with
the original to float32 precision.

The workers compute their solids on one thread each (`studio.engine.WORKER_THREAD_ENV`), and the
process that owns the pool does too (`cad.primitive.one_geometry_thread`): with a process per
core, manifold3d's own helper threads would only take CPU from the other tabs' builds.
"""

from __future__ import annotations

from cad.part import Part, PartWire, add_built_part, build_part_wire, build_parts, parts_to_build
from cad.primitive import one_geometry_thread
from studio.design import GripperDesign
from studio.engine import EngineError
from studio.pipe_workers import PipeWorkers


class CadPool:
    """A pool of `processes` worker processes that build parts; started at once, closed by `close()`.

    Args:
        processes: worker processes (>= 1).
    """

    def __init__(self, processes: int) -> None:
        if processes < 1:
            raise EngineError(f"cad processes = {processes}: allowed is a whole number >= 1")
        self.processes = processes
        one_geometry_thread()  # this process rebuilds solids from the workers' meshes: on its own thread
        self._runner = PipeWorkers(processes)
        self._runner.map(build_part_wire, [(GripperDesign(), "knuckle", "draft")] * processes)  # start them now

    def build_parts(self, design: GripperDesign, resolution: str) -> dict[str, Part]:
        """Every part of `design` (cad.part.build_parts), the missing ones built in the pool at once."""
        self._build(design, parts_to_build(design, resolution), resolution)
        return build_parts(design, resolution)

    def build_next_part(self, design: GripperDesign, resolution: str) -> str | None:
        """Build the first part the cache lacks in the pool; its name, or None when every part is built."""
        missing = parts_to_build(design, resolution)[:1]
        self._build(design, missing, resolution)
        return missing[0] if missing else None

    def _build(self, design: GripperDesign, names: list[str], resolution: str) -> None:
        wires: list[PartWire] = self._runner.map(build_part_wire, [(design, n, resolution) for n in names])
        for wire in wires:
            add_built_part(design, Part.from_wire(wire))

    def close(self) -> None:
        self._runner.close()
