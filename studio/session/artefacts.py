"""The Session's artefacts of the current design: parts, the free closing and its preview, readouts, exports."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import trimesh

from cad.assembly import INSTANCES, assemble, check_collisions
from cad.check import PART_COUNTS, check_parts, total_printed_mass_g
from cad.export import export_3mf_download, export_stl_bytes, export_urdf_files, export_zip_bytes, plate_layouts
from cad.part import PART_NAMES, Part, build_part, build_parts, parts_to_build
from cad.primitive import check_resolution
from studio.derived import derive
from studio.design import GripperDesign, design_to_text
from studio.errors import StudioError
from studio.mechanism import FingerMechanism, MotorModel
from studio.planar import PlanarClosing, close_against_outline
from studio.session.state import Derived, SessionState
from studio.session.views import PartRow, Printability, format_readout


class ArtefactsPart(SessionState):
    """What the current design makes: meshes, the closing preview, derived numbers, print checks, files."""

    # ------------------------------------------------------------ geometry and preview

    @property
    def instances(self) -> dict[str, str]:
        """Scene instance name -> part name (two fingers share their parts)."""
        return dict(INSTANCES)

    def cad_parts(self, resolution: str = "draft") -> dict[str, Part]:
        """Every printed part (cad.part.Part) at 'draft' or 'print' resolution, or 'live' (a view's only).

        cad caches each part by the design fields it reads, so a one-slider change rebuilds only
        the parts that field touches and an unchanged part comes back as the same object.
        """
        check_resolution(resolution)  # cad's list of resolutions, named in its error
        if self.cad_pool is not None:
            return self.cad_pool.build_parts(self._design, resolution)
        return build_parts(self._design, resolution)

    def build_next_part(self, resolution: str) -> str | None:
        """Build one part of the current design not built yet at `resolution`; its name, or None when all are.

        The server's settle calls it once per turn, so that an edit never waits for a whole print rebuild.
        """
        if self.cad_pool is not None:
            return self.cad_pool.build_next_part(self._design, resolution)
        missing = parts_to_build(self._design, resolution)[:1]
        for name in missing:
            build_part(self._design, name, resolution)
        return missing[0] if missing else None

    def parts(self, resolution: str = "draft") -> dict[str, trimesh.Trimesh]:
        """Meshes (mm, print frame) of every printed part; `preview_poses` poses them."""
        return {name: part.mesh for name, part in self.cad_parts(resolution).items()}

    def closing(self) -> PlanarClosing:
        """The free closing (no object) of the current design under the quasi-static law.

        In free air the joint-angle history depends only on the tendon network and the motor, so
        it is cached by those: dragging a length slider does not recompute it.
        """
        d = self._design
        key = (FingerMechanism.from_design(d), MotorModel.from_design(d))
        return self._closing.get_or_make(key, lambda: close_against_outline(d, None))

    def preview_state(self, fraction: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint angles (2, 2) rad, carriage travel (2,) mm and spool angle (2,) rad at a closing fraction.

        Args:
            fraction: 0 = open, 1 = the end of the free closing; None uses `preview_fraction`.
        """
        f = self.preview_fraction if fraction is None else float(fraction)
        if not 0.0 <= f <= 1.0:
            raise StudioError(f"closing fraction {f!r} is out of range; allowed: 0 to 1")
        c = self.closing()
        n = len(c.q_rad)
        s = np.concatenate([[0.0], np.arange(1, n + 1) / n])
        q_hist = np.concatenate([np.zeros((1, 2, 2)), c.q_rad])
        u_hist = np.concatenate([[0.0], c.travel_mm[:n]])
        q = np.stack([[np.interp(f, s, q_hist[:, i, j]) for j in (0, 1)] for i in (0, 1)])
        u = float(np.interp(f, s, u_hist))
        carriage = np.array([u, u])
        spool = carriage / self._design.spool_radius_mm
        return q, carriage, spool

    def preview_poses(self, fraction: float | None = None) -> dict[str, np.ndarray]:
        """gripper_T_instance (4x4, mm) of every instance at a closing fraction (see `preview_state`)."""
        q, carriage, spool = self.preview_state(fraction)
        return assemble(self._design, q, carriage, spool)

    # ------------------------------------------------------------ readouts

    def derived(self) -> Derived:
        """Pulley ratio, free-closing ratio, stall forces, ejection verdict (studio.derived); cached."""
        d = self._design
        return self._derived.get_or_make(d, lambda: derive(d))

    def printability(self, resolution: str = "draft") -> Printability:
        """Print checks per part (cad.check): PLA mass, bed fit, watertightness; and the warnings; cached."""
        d = self._design
        return self._printability.get_or_make((d, resolution), lambda: printability_of(d, resolution))

    def check_collisions(self) -> str:
        """Whether fingers, palm and links collide anywhere over the joint range (cad.assembly)."""
        return check_collisions(self._design).message()

    def readout_text(self) -> str:
        """A Markdown readout of the derived quantities and printability of the current design."""
        return format_readout(self.derived(), self.printability())

    # ------------------------------------------------------------ exports (bytes)

    def export_design(self, fmt: str = "toml") -> bytes:
        """The design file (TOML or JSON)."""
        return design_to_text(self._design, fmt).encode("utf-8")

    def export_stl_zip(self, resolution: str = "print") -> bytes:
        """A zip of one binary STL per printed part (mm, print frame, flat face down)."""
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for name in PART_NAMES:
                zf.writestr(f"{name}.stl", export_stl_bytes(self._design, name, resolution))
        return buf.getvalue()

    def export_3mf(self, resolution: str = "print") -> tuple[str, bytes]:
        """(file name, bytes) of the 3MF plate with every printed part of one gripper (mm), or a zip of
        the plates when the parts need several beds."""
        return export_3mf_download(self._design, resolution)

    def export_urdf_zip(self, resolution: str = "draft") -> bytes:
        """The URDF package (gripper.urdf, meshes/*.stl) as a zip."""
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            for rel, data in export_urdf_files(self._design, resolution).items():
                zf.writestr(f"gripper_urdf/{rel}", data)
        return buf.getvalue()

    def export_bundle(self, resolution: str = "print") -> bytes:
        """Everything in one zip: STLs, 3MF, URDF package, BOM, print checks, design file."""
        return export_zip_bytes(self._design, resolution)


def printability_of(design: GripperDesign, resolution: str = "draft") -> Printability:
    """Print checks per part (cad.check): PLA mass, bed fit, watertightness; and the warnings."""
    checks = check_parts(design, resolution)
    warnings = []
    for name, c in checks.items():
        if not c.fits_bed:
            warnings.append(f"{name} ({c.footprint_mm[1]:.0f} x {c.footprint_mm[0]:.0f} x {c.size_mm[2]:.0f} mm) "
                            "does not fit the print bed")
        if not (c.watertight and c.stl_watertight):
            warnings.append(f"{name} is not watertight")
        if c.status != "NoError":
            warnings.append(f"{name}: manifold status {c.status}")
    rows = [PartRow(part=n, count=PART_COUNTS[n], mass_g=c.mass_g, fits_bed=c.fits_bed, size_mm=c.size_mm,
                    ok=c.ok) for n, c in checks.items()]
    fits = all(c.fits_bed for c in checks.values())
    plates = len(plate_layouts(design, resolution)) if fits else 0
    return Printability(parts=rows, total_mass_g=total_printed_mass_g(checks), fits_bed=fits, plates=plates,
                        warnings=warnings)
