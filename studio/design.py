"""GripperDesign: the one flat, frozen design record (mm, deg, g, N, N·mm at this boundary).

Every field carries its unit in its name and its bounds, step, label and panel group in its
metadata (a FieldSpec, studio/design_fields.py; where each default comes from is in
studio/design_provenance.py). That metadata is the single source for validation, CLI help, the
studio's sliders, the optimiser's bounds and the property tests' strategies. Load/save TOML and JSON with a
schema version; unknown keys are errors, missing keys take their defaults.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import os
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tomli_w

from studio.design_fields import FieldSpec as FieldSpec
from studio.design_fields import choice_field, num_field
from studio.design_provenance import PROVENANCE as PROVENANCE
from studio.design_provenance import SOURCES as SOURCES
from studio.errors import DesignError, quote
from studio.files import FileError, read_regular_file
from studio.files import write_atomic as write_atomic  # re-exported: callers write design files through it
from studio.mechanisms import network_names

SCHEMA_VERSION = 1

MECHANISMS: tuple[str, ...] = network_names()
MOTOR_RATING_SIDES: tuple[str, ...] = ("motor_shaft", "output_shaft")

#: Default proximal open stop, chosen by measurement (docs/verdicts.md): the paper gives no open angle.
OPEN_STOP_DEFAULT_DEG = -20.0
#: A torsion spring's legs stand 180° - preload apart at the open stop and close by the flexion range;
#: beyond this total they would meet (the spring seats cannot hold it).
SPRING_LEG_SWEEP_MAX_DEG = 180.0

#: Panel groups, in the order the studio shows them.
GROUPS: tuple[str, ...] = ("Links", "Pulleys & springs", "Motor & tendon", "Mechanism", "Sensors", "Print")


@dataclass(frozen=True)
class GripperDesign:
    """A complete, validated gripper design. Construct, then `replace(**changes)` to edit."""

    # --- links (paper Table 1; defaults are the paper's optimum) ---
    knuckle_length_mm: float = num_field(
        34.2, 25.0, 35.0, 0.1, "Knuckle length [mm]", "Links",
        "palm-fixed knuckle, palm face to proximal joint axis (paper Table 1: 25-35)", optimisable=True)
    proximal_length_mm: float = num_field(
        58.4, 45.0, 75.0, 0.1, "Proximal length [mm]", "Links",
        "proximal phalanx, joint axis to joint axis (paper Table 1: 45-75)", optimisable=True)
    distal_length_mm: float = num_field(
        44.4, 25.0, 45.0, 0.1, "Distal length [mm]", "Links",
        "distal phalanx, joint axis to fingertip (paper Table 1: 25-45)", optimisable=True)
    link_width_mm: float = num_field(
        20.0, 12.0, 30.0, 0.5, "Link width [mm]", "Links", "finger width along the joint axes")
    link_thickness_mm: float = num_field(
        18.0, 10.0, 30.0, 0.5, "Link thickness [mm]", "Links",
        "finger thickness in the closing plane (palmar face to back face)")
    palm_width_mm: float = num_field(
        90.0, 50.0, 140.0, 0.5, "Palm width [mm]", "Links", "distance between the two fingers' joint axes")
    proximal_joint_limit_deg: float = num_field(
        90.0, 30.0, 120.0, 1.0, "Proximal joint limit [deg]", "Links", "flexion stop of the proximal joint")
    distal_joint_limit_deg: float = num_field(
        90.0, 30.0, 120.0, 1.0, "Distal joint limit [deg]", "Links", "flexion stop of the distal joint")
    proximal_open_stop_deg: float = num_field(
        OPEN_STOP_DEFAULT_DEG, -45.0, 0.0, 1.0, "Proximal open stop [deg]", "Links",
        "opening stop of the proximal joint; negative opens past parallel, so the fingers splay and can "
        "straddle and wrap wider objects (the stop lug on the knuckle's fork is turned to match)")
    distal_open_stop_deg: float = num_field(
        0.0, -30.0, 0.0, 1.0, "Distal open stop [deg]", "Links",
        "opening stop of the distal joint relative to the proximal; negative lets the distal bend back")

    # --- pulleys and springs ---
    proximal_pulley_radius_mm: float = num_field(
        8.1, 3.0, 12.0, 0.1, "Proximal pulley radius [mm]", "Pulleys & springs",
        "joint pulley at the knuckle-proximal joint (tendon moment arm)")
    distal_pulley_radius_mm: float = num_field(
        6.0, 3.0, 12.0, 0.1, "Distal pulley radius [mm]", "Pulleys & springs",
        "joint pulley at the proximal-distal joint; default ratio 8.1/6.0 = 1.35 (paper)")
    proximal_spring_nmm_per_rad: float = num_field(
        20.0, 1.0, 200.0, 0.5, "Proximal spring [N·mm/rad]", "Pulleys & springs",
        "spiral (torsion) return spring at the proximal joint")
    distal_spring_nmm_per_rad: float = num_field(
        11.0, 1.0, 200.0, 0.5, "Distal spring [N·mm/rad]", "Pulleys & springs",
        "spiral return spring at the distal joint; default tuned so r1²/k1 = r2²/k2")
    proximal_spring_preload_deg: float = num_field(
        10.0, 0.0, 90.0, 1.0, "Proximal spring preload [deg]", "Pulleys & springs",
        "pre-twist of the proximal spring at the open stop (proximal_open_stop_deg)")
    distal_spring_preload_deg: float = num_field(
        10.0, 0.0, 90.0, 1.0, "Distal spring preload [deg]", "Pulleys & springs",
        "pre-twist of the distal spring at the open stop (distal_open_stop_deg)")
    spool_radius_mm: float = num_field(
        5.0, 3.0, 15.0, 0.1, "Spool radius [mm]", "Pulleys & springs", "motor spool (drum) radius")
    joint_damping_nmms_per_rad: float = num_field(
        0.1, 0.0, 10.0, 0.01, "Joint damping [N·mm·s/rad]", "Pulleys & springs",
        "viscous damping at each joint (simulation)")

    # --- motor and tendon (paper §IV gearmotor) ---
    motor_stall_torque_nm: float = num_field(
        0.0125, 0.001, 0.5, 0.0005, "Motor stall torque [N·m]", "Motor & tendon",
        "paper: 0.0125 N·m; which shaft it belongs to is motor_rating_side")
    motor_rated_torque_nm: float = num_field(
        0.00569, 0.0005, 0.5, 0.0001, "Motor rated torque [N·m]", "Motor & tendon", "paper: 0.00569 N·m")
    motor_no_load_speed_rpm: float = num_field(
        1200.0, 10.0, 30000.0, 10.0, "Motor no-load speed [rpm]", "Motor & tendon", "paper: 1200 rpm")
    motor_gear_ratio: float = num_field(
        100.0, 1.0, 1000.0, 1.0, "Gear ratio", "Motor & tendon", "built-in gearbox (paper: 100:1)")
    gearbox_efficiency_ratio: float = num_field(
        0.6, 0.2, 1.0, 0.01, "Gearbox efficiency", "Motor & tendon",
        "used only when the ratings are motor-shaft figures")
    motor_rating_side: str = choice_field(
        "motor_shaft", MOTOR_RATING_SIDES, "Ratings belong to", "Motor & tendon",
        "motor_shaft: torque and speed are the motor's, the gearbox multiplies torque by ratio*efficiency "
        "and divides speed (the self-consistent reading, docs/physics.md); output_shaft: the figures "
        "are at the spool already")
    motor_mass_g: float = num_field(50.0, 5.0, 500.0, 1.0, "Motor mass [g]", "Motor & tendon", "paper: 50 g")
    motor_stall_current_a: float = num_field(
        0.75, 0.05, 10.0, 0.01, "Motor stall current [A]", "Motor & tendon",
        "not in the paper: typical of a 6 V micro gearmotor; current is modelled proportional to torque")
    motor_shaft_diameter_mm: float = num_field(
        3.0, 2.0, 6.0, 0.1, "Motor shaft diameter [mm]", "Motor & tendon", "D-shaft of the gearmotor")
    tendon_force_limit_n: float = num_field(
        40.0, 1.0, 300.0, 0.5, "Tendon force limit [N]", "Motor & tendon",
        "current limit of the driver expressed as tendon force; the motor stalls at the lower of this and "
        "its stall force")
    tendon_diameter_mm: float = num_field(
        0.8, 0.3, 1.5, 0.05, "Tendon diameter [mm]", "Motor & tendon", "braided line (e.g. Dyneema)")
    tendon_stiffness_n_per_mm: float = num_field(
        50.0, 1.0, 500.0, 1.0, "Tendon stiffness [N/mm]", "Motor & tendon",
        "axial stiffness of the tendon between spool and pulleys (simulation)")

    # --- mechanism ---
    mechanism: str = choice_field(
        "movable_pulley", MECHANISMS, "Mechanism", "Mechanism",
        "movable_pulley (paper eq. 9-13), sequential (one link after the other), coupled (eq. 1-4), "
        "spring_tendon (eq. 5-8)")
    spring_tendon_stiffness_n_per_mm: float = num_field(
        2.0, 0.1, 50.0, 0.1, "Stretchable-branch spring [N/mm]", "Mechanism",
        "linear spring in the first tendon branch of spring_tendon (paper eq. 5)")
    coupled_pass_radius_mm: float = num_field(
        0.0, 0.0, 6.0, 0.1, "Pass-over radius r₁² [mm]", "Mechanism",
        "radius at which the second branch passes the proximal joint (paper eq. 4; 0 = through the axis)")
    finger_friction_ratio: float = num_field(
        0.8, 0.1, 2.0, 0.05, "Finger friction μ", "Mechanism", "static friction coefficient of the finger surface")

    # --- sensors ---
    sensor_resolution_bits: int = num_field(
        12, 8, 16, 1, "Hall encoder resolution [bits]", "Sensors", "absolute magnetic encoder", kind="int")
    sensor_noise_deg: float = num_field(
        0.1, 0.0, 2.0, 0.01, "Hall encoder noise [deg]", "Sensors", "standard deviation of the reading")
    sensor_rate_hz: float = num_field(200.0, 10.0, 1000.0, 10.0, "Hall sample rate [Hz]", "Sensors", "readings per s")
    magnet_diameter_mm: float = num_field(
        4.0, 2.0, 8.0, 0.5, "Magnet diameter [mm]", "Sensors", "diametral magnet on the joint axis")
    magnet_thickness_mm: float = num_field(2.0, 1.0, 4.0, 0.5, "Magnet thickness [mm]", "Sensors", "magnet height")

    # --- print ---
    pin_diameter_mm: float = num_field(3.0, 2.0, 5.0, 0.1, "Pin diameter [mm]", "Print", "steel joint pins")
    print_clearance_mm: float = num_field(
        0.25, 0.05, 0.6, 0.05, "Print clearance [mm]", "Print", "radial clearance on bores that turn")
    min_wall_mm: float = num_field(1.2, 0.8, 3.0, 0.1, "Minimum wall [mm]", "Print", "thinnest printed wall")
    pla_density_g_per_cm3: float = num_field(1.24, 1.0, 1.5, 0.01, "PLA density [g/cm³]", "Print", "filament density")
    infill_ratio: float = num_field(0.3, 0.05, 1.0, 0.05, "Infill", "Print", "infill fraction inside the shells")
    shell_thickness_mm: float = num_field(1.2, 0.4, 3.0, 0.1, "Shell thickness [mm]", "Print", "perimeters + skins")
    bed_x_mm: float = num_field(220.0, 100.0, 500.0, 5.0, "Bed X [mm]", "Print", "printer bed size")
    bed_y_mm: float = num_field(220.0, 100.0, 500.0, 5.0, "Bed Y [mm]", "Print", "printer bed size")
    bed_z_mm: float = num_field(250.0, 100.0, 500.0, 5.0, "Bed Z [mm]", "Print", "printer build height")

    def __post_init__(self) -> None:
        for spec in FIELD_SPECS.values() if FIELD_SPECS else _build_specs():
            value = spec.check(getattr(self, spec.name))
            object.__setattr__(self, spec.name, value)
        _check_cross_field_rules(self)

    def replace(self, **changes: Any) -> GripperDesign:
        """Return a new, re-validated design; unknown names get a 'did you mean'."""
        for name in changes:
            field_spec(name)
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return {spec.name: getattr(self, spec.name) for spec in FIELD_SPECS.values()}

    def values(self, names: Iterable[str]) -> tuple[Any, ...]:
        """The values of the named fields (cache keys for the parts a field touches)."""
        return tuple(getattr(self, n) for n in names)

    # --- derived quantities used across the pipeline, SI-free (mm, rad) ---
    @property
    def pulley_ratio(self) -> float:
        """r_proximal / r_distal: dq2/dq1 when both pulley branches take equal travel (paper: 1.35)."""
        return self.proximal_pulley_radius_mm / self.distal_pulley_radius_mm

    @property
    def joint_limits_rad(self) -> tuple[float, float]:
        """The flexion stops (upper joint limits)."""
        return (math.radians(self.proximal_joint_limit_deg), math.radians(self.distal_joint_limit_deg))

    @property
    def open_stops_rad(self) -> tuple[float, float]:
        """The open stops (lower joint limits; negative = open past parallel)."""
        return (math.radians(self.proximal_open_stop_deg), math.radians(self.distal_open_stop_deg))


def _build_specs() -> list[FieldSpec]:
    specs: list[FieldSpec] = []
    for f in dataclasses.fields(GripperDesign):
        meta = dict(f.metadata["spec"])
        kind, note = PROVENANCE.get(f.name, ("", ""))
        if kind not in SOURCES or not note:
            raise RuntimeError(f"design field {f.name!r} has no provenance (paper/derived/assumed with a note)")
        specs.append(FieldSpec(name=f.name, default=f.default, source=kind, source_note=note, **meta))
    return specs


FIELD_SPECS: dict[str, FieldSpec] = {}
FIELD_SPECS.update({s.name: s for s in _build_specs()})


def field_spec(name: str) -> FieldSpec:
    """The spec of a field, or a DesignError with a 'did you mean' and the list of fields."""
    try:
        return FIELD_SPECS[name]
    except KeyError:
        close = difflib.get_close_matches(name, FIELD_SPECS, n=3) if isinstance(name, str) and len(name) < 80 else []
        hint = f" Did you mean {', '.join(close)}?" if close else ""
        raise DesignError(
            f"unknown design field {quote(name)}.{hint} Fields: {', '.join(FIELD_SPECS)}", str(name)[:80]
        ) from None


def optimisable_fields() -> list[FieldSpec]:
    """The link-length coordinates of the paper's optimisation (Table 1 bounds)."""
    return [s for s in FIELD_SPECS.values() if s.optimisable]


def _check_cross_field_rules(d: GripperDesign) -> None:
    for joint in ("proximal", "distal"):
        preload = getattr(d, f"{joint}_spring_preload_deg")
        sweep = preload + getattr(d, f"{joint}_joint_limit_deg") - getattr(d, f"{joint}_open_stop_deg")
        if sweep > SPRING_LEG_SWEEP_MAX_DEG:
            most = preload + getattr(d, f"{joint}_joint_limit_deg") - SPRING_LEG_SWEEP_MAX_DEG
            raise DesignError(
                f"{joint}_open_stop_deg={getattr(d, f'{joint}_open_stop_deg'):g} with {joint}_joint_limit_deg="
                f"{getattr(d, f'{joint}_joint_limit_deg'):g} and {joint}_spring_preload_deg={preload:g} winds the "
                f"torsion spring {sweep:g}° from relaxed, past the {SPRING_LEG_SWEEP_MAX_DEG:g}° at which its legs "
                f"meet in the seat; allowed: {joint}_open_stop_deg >= {most:g}", f"{joint}_open_stop_deg")
    bore_r = d.pin_diameter_mm / 2 + d.print_clearance_mm
    for joint in ("proximal", "distal"):
        r = getattr(d, f"{joint}_pulley_radius_mm")
        name = f"{joint}_pulley_radius_mm"
        groove_bottom = r - d.tendon_diameter_mm
        need = bore_r + d.min_wall_mm
        if groove_bottom < need:
            raise DesignError(
                f"{name}={r:g} is too small: its tendon groove bottom ({groove_bottom:.2f} mm) must leave "
                f"min_wall_mm={d.min_wall_mm:g} around the pin bore (radius {bore_r:.2f} mm); allowed: "
                f">= {need + d.tendon_diameter_mm:.2f} mm with this pin, clearance, wall and tendon",
                name,
            )
        outer = r + d.tendon_diameter_mm / 2
        if outer > d.link_thickness_mm / 2:
            raise DesignError(
                f"{name}={r:g} does not fit in link_thickness_mm={d.link_thickness_mm:g}: pulley plus tendon "
                f"({outer:.2f} mm) must stay inside half the thickness ({d.link_thickness_mm / 2:.2f} mm); "
                f"allowed: <= {d.link_thickness_mm / 2 - d.tendon_diameter_mm / 2:.2f} mm",
                name,
            )
    magnet_need = d.magnet_diameter_mm + 2 * d.min_wall_mm
    if magnet_need > d.link_thickness_mm - 2 * d.min_wall_mm:
        raise DesignError(
            f"magnet_diameter_mm={d.magnet_diameter_mm:g} leaves no wall in link_thickness_mm="
            f"{d.link_thickness_mm:g}; allowed: <= {d.link_thickness_mm - 4 * d.min_wall_mm:.2f} mm",
            "magnet_diameter_mm",
        )
    tongue = d.link_width_mm - 2 * (2 * d.min_wall_mm + d.print_clearance_mm)
    if tongue < max(4.0, d.magnet_thickness_mm + 2 * d.min_wall_mm):
        raise DesignError(
            f"link_width_mm={d.link_width_mm:g} leaves a {tongue:.2f} mm tongue between the fork cheeks "
            f"(2 x {2 * d.min_wall_mm:g} mm walls and clearance); allowed: a tongue of at least "
            f"{max(4.0, d.magnet_thickness_mm + 2 * d.min_wall_mm):.2f} mm",
            "link_width_mm",
        )
    gap = d.palm_width_mm - d.link_thickness_mm
    if gap < 25.0:
        raise DesignError(
            f"palm_width_mm={d.palm_width_mm:g} leaves {gap:.1f} mm between the open fingers of "
            f"link_thickness_mm={d.link_thickness_mm:g}; allowed: palm_width_mm >= "
            f"{d.link_thickness_mm + 25.0:g}",
            "palm_width_mm",
        )
    shaft_need = d.motor_shaft_diameter_mm / 2 + d.min_wall_mm + d.tendon_diameter_mm
    if d.spool_radius_mm < shaft_need:
        raise DesignError(
            f"spool_radius_mm={d.spool_radius_mm:g} is too small for motor_shaft_diameter_mm="
            f"{d.motor_shaft_diameter_mm:g} with a wall and a tendon groove; allowed: >= {shaft_need:.2f}",
            "spool_radius_mm",
        )
    if d.motor_rated_torque_nm > d.motor_stall_torque_nm:
        raise DesignError(
            f"motor_rated_torque_nm={d.motor_rated_torque_nm:g} exceeds motor_stall_torque_nm="
            f"{d.motor_stall_torque_nm:g}; allowed: rated <= stall",
            "motor_rated_torque_nm",
        )
    if d.coupled_pass_radius_mm >= d.proximal_pulley_radius_mm:
        raise DesignError(
            f"coupled_pass_radius_mm={d.coupled_pass_radius_mm:g} must be below proximal_pulley_radius_mm="
            f"{d.proximal_pulley_radius_mm:g} (paper eq. 4: r1¹ - r1² > 0 or the distal never closes); "
            f"allowed: < {d.proximal_pulley_radius_mm:g}",
            "coupled_pass_radius_mm",
        )


# ---------------------------------------------------------------- files


#: The largest design file read (a design is about 2 KB; anything near this is not a design).
MAX_DESIGN_FILE_BYTES = 1024 * 1024

DESIGN_FORMATS: tuple[str, ...] = ("toml", "json")


def design_from_mapping(data: Mapping[str, Any], *, source: str = "design") -> GripperDesign:
    """Build a design from a flat mapping (file contents); unknown keys and bad versions are errors."""
    data = dict(data)
    version = data.pop("schema_version", SCHEMA_VERSION)
    if isinstance(version, bool) or version != SCHEMA_VERSION:
        raise DesignError(
            f"{source}: schema_version={quote(version)} is not supported; allowed: {SCHEMA_VERSION}",
            "schema_version",
        )
    for key in data:
        try:
            field_spec(key)
        except DesignError as exc:
            raise DesignError(f"{source}: {exc}", key) from None
    return GripperDesign(**data)


def design_from_text(raw: bytes | str, fmt: str, *, source: str = "design file") -> GripperDesign:
    """Parse design file contents (TOML or JSON) into a validated design.

    The one reader behind `load_design` and the studio's "Open design file": whatever the bytes,
    the answer is a design or a DesignError (bad encoding, syntax, nesting, size, values).
    """
    if fmt not in DESIGN_FORMATS:
        raise DesignError(f"{source}: unknown format {quote(fmt)}; allowed: .toml, .json")
    if len(raw) > MAX_DESIGN_FILE_BYTES:
        raise DesignError(f"{source} is over {MAX_DESIGN_FILE_BYTES} bytes; a design file is a few KB")
    try:
        text = raw.decode("utf-8") if isinstance(raw, bytes) else raw
        data = json.loads(text) if fmt == "json" else tomllib.loads(text)
    except RecursionError:
        raise DesignError(f"{source} is nested too deeply to be a design; a design is one flat table") from None
    except (ValueError, UnicodeError) as exc:  # JSON/TOML syntax, bad UTF-8, a 5,000-digit integer
        reason = " ".join(str(exc).split())[:200]
        raise DesignError(f"{source} is not valid {fmt.upper()}: {reason}") from None
    if not isinstance(data, dict):
        raise DesignError(f"{source} must hold a table of fields, not {type(data).__name__}")
    return design_from_mapping(data, source=source)


def load_design(path: str | os.PathLike[str]) -> GripperDesign:
    """Load a design from a .toml or .json file (a regular file of at most 1 MB).

    Raises:
        DesignError: unreadable, not a regular file (a FIFO is refused without blocking), too
            large, unknown suffix, bad syntax or bad values; names the file.
    """
    p = Path(path)
    fmt = p.suffix.lower().lstrip(".")
    name = repr(str(p)) if len(str(p)) <= 120 else quote(str(p), 120)
    if fmt not in DESIGN_FORMATS:
        raise DesignError(f"design file {name}: unknown format {quote(p.suffix)}; allowed: .toml, .json")
    try:
        raw = read_regular_file(p, MAX_DESIGN_FILE_BYTES, "design file")
    except FileError as exc:
        raise DesignError(str(exc)) from None
    return design_from_text(raw, fmt, source=f"design file {name}")


def design_to_text(design: GripperDesign, fmt: str = "toml") -> str:
    data = {"schema_version": SCHEMA_VERSION, **design.to_dict()}
    if fmt == "json":
        return json.dumps(data, indent=2) + "\n"
    if fmt == "toml":
        return tomli_w.dumps(data)
    raise DesignError(f"design format {fmt!r} is not supported; allowed: toml, json")


def save_design(design: GripperDesign, path: str | os.PathLike[str]) -> Path:
    """Save as TOML or JSON (by suffix), atomically."""
    p = Path(path)
    fmt = p.suffix.lower().lstrip(".")
    return write_atomic(p, design_to_text(design, fmt))


def apply_overrides(design: GripperDesign, assignments: Iterable[str]) -> GripperDesign:
    """Apply CLI `field=value` strings; errors name the field, the value and what is allowed."""
    changes: dict[str, Any] = {}
    for item in assignments:
        if "=" not in item:
            raise DesignError(f"--set {quote(item)}: expected field=value, e.g. proximal_length_mm=60")
        name, _, text = item.partition("=")
        spec = field_spec(name.strip())
        changes[spec.name] = spec.parse(text.strip())
    return design.replace(**changes)
