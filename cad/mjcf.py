"""MJCF (MuJoCo) model of the gripper: the URDF's bodies, meshes and PLA inertias, native tendons, the motor.

SI units and radians in the file (`<compiler angle="radian"/>`: MJCF's default is degrees); meshes
are the URDF package's binary STL in mm with scale 0.001, so the two descriptions share every
file under meshes/. Body frames are the URDF link frames (aligned with the gripper frame at q = 0,
on the joint axis); finger 1's geoms are finger 0's turned 180° about z.

The physics is written in MuJoCo's own terms rather than as torques from Python:

* joint ranges run from the design's open stops to its flexion stops (as the URDF's limits);
* spiral springs are joint `stiffness` with `springref` = open − preload (τ = −k (q − open + preload));
* the motor spool is a hinge whose armature is the rotor inertia reflected through the gearbox;
  the gearmotor is a `general` actuator on it with the torque-speed line as gain and affine
  velocity bias, clipped by `forcerange` to the driver's limit; the gearbox loss is the spool's
  joint damping (it is not clipped, as in `studio.sim.actuation`);
* each tendon network is a fixed tendon L = Σ cⱼ qⱼ − r_spool θ, a stiff spring with a dead band
  (`springlength="L₀ …"`, L₀ = Σ cⱼ openⱼ its length at the open stops) so that it pulls when wound
  (L < L₀) and goes slack instead of pushing;
  the joint coefficients cⱼ are ∂L/∂qⱼ, the moment arms of the network:

  - movable_pulley: cⱼ = rⱼ/2 (the floating pulley halves the take-up; a blocked joint leaves the
    whole travel to the other: MuJoCo's fixed tendon *is* the differential);
  - sequential: cⱼ = rⱼ, one line over both pulleys, the distal spring preloaded so that it waits
    (`FingerMechanism.from_design` raises that preload);
  - coupled: the paper's split ((r₁ + r₁²)/2, r₂/2) and a joint equality q₂ = ratio · q₁ (eq. 4):
    the non-stretchable network moves both links together and a blocked link stops both;
  - spring_tendon: the inextensible second branch (r₁², r₂) carries the motor tendon and a
    second tendon ((r₁ − r₁²), −r₂) with the branch spring's stiffness moves part of the tension
    onto the first branch when the second one takes up more than the first (eq. 5-8).

The knot networks' branch lines are treated as inextensible next to the motor tendon (the
pybullet drive gives them twice its stiffness); that is the one modelling difference.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cad import layout as geo
from cad.assembly import gripper_T_finger
from cad.urdf import ROBOT_NAME, LinkAssets, MassProperties, link_assets
from studio.design import MECHANISMS, GripperDesign, write_atomic
from studio.errors import GeometryError
from studio.gearmotor import SpoolDynamics
from studio.mechanism import FingerMechanism, coupled_ratio

MM = 1e-3
MODEL_FILE = "gripper.xml"
#: The spring tendons' dead band: slack for any length above 0 (up to this bound, never reached).
SLACK_BAND_M = 10.0
FINGER_PARTS = ("knuckle", "proximal", "distal", "carriage", "spool")
LINKS = ("proximal", "distal")


@dataclass(frozen=True)
class Recipe:
    """The `<option>` block: integrator, step and contact solver (see docs/mujoco.md for the measurements)."""

    timestep_s: float = 0.002
    integrator: str = "implicitfast"
    solver: str = "Newton"
    cone: str = "elliptic"
    impratio: float = 10.0
    noslip_iterations: int = 0
    iterations: int = 50
    tolerance: float = 1e-6
    #: Joint-limit and coupling softness (time constant, damping ratio); MuJoCo needs the time
    #: constant ≥ 2·dt. MuJoCo scales a constraint's stiffness with the inertia it acts on, so on
    #: these light links its default impedance (0.9 … 0.95) let the coupled network's distal stray
    #: 1.1 rad from the ratio under a 40 N tendon; near-hard impedance keeps it to hundredths.
    limit_timeconst_s: float = 0.004
    limit_solimp: tuple[float, float, float] = (0.99, 0.999, 0.001)
    #: Contact margins [m] of the gripper's and the object's hulls: a contact acts within this
    #: distance, as if the hull were grown by it (MuJoCo takes the larger margin of a pair).
    #: pybullet grows every convex hull by ~1 mm (measured: a hull rests 1 mm above the table, two
    #: hulls 2 mm apart); see docs/mujoco.md (the cross-check on planned grasps) for what it changes.
    gripper_margin_m: float = 0.0
    object_margin_m: float = 0.0


DEFAULT_RECIPE = Recipe()

#: Collision bits: the table and the object are bit 1; palm and knuckles bit 2; each finger's
#: phalanges its own bit, so that the two fingers touch each other but no finger touches the palm.
_WORLD, _PALM, _FINGER = 1, 2, (4, 8)


def finger_conaffinity(finger: int) -> int:
    return _WORLD | _FINGER[1 - finger]


def tendon_coefficients_m(design: GripperDesign, mechanism: str) -> dict[str, tuple[float, float]]:
    """Joint coefficients (∂L/∂q₁, ∂L/∂q₂) [m] of each fixed tendon of one finger's network, by role."""
    r1, r2 = design.proximal_pulley_radius_mm * MM, design.distal_pulley_radius_mm * MM
    r12 = design.coupled_pass_radius_mm * MM
    if mechanism == "movable_pulley":
        return {"tendon": (r1 / 2, r2 / 2)}
    if mechanism == "sequential":
        return {"tendon": (r1, r2)}
    if mechanism == "coupled":
        return {"tendon": ((r1 + r12) / 2, r2 / 2)}
    if mechanism == "spring_tendon":
        return {"tendon": (r12, r2), "spring_branch": (r1 - r12, -r2)}
    raise GeometryError(f"mechanism {mechanism!r} is unknown; choose one of: {', '.join(MECHANISMS)}")


def _fmt(values: np.ndarray | tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{(0.0 if abs(float(v)) < 1e-15 else float(v)):.9g}" for v in values)


def _num(v: float) -> str:
    return f"{float(v):.9g}"


def _inertial(body: ET.Element, mp: MassProperties, turned: bool) -> None:
    rz = np.diag([-1.0, -1.0, 1.0]) if turned else np.eye(3)
    i = rz @ mp.inertia_kg_m2 @ rz.T
    ET.SubElement(body, "inertial", pos=_fmt(rz @ mp.com_m), mass=_num(mp.mass_kg),
                  fullinertia=_fmt((i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2])))


def _geoms(body: ET.Element, part: str, assets: LinkAssets, turned: bool, visual: bool,
           collision_class: str | None) -> None:
    quat = "0 0 0 1" if turned else "1 0 0 0"
    if visual:
        ET.SubElement(body, "geom", {"class": "visual", "mesh": part, "quat": quat})
    if collision_class is None:
        return
    for k in range(assets.num_pieces[part]):
        ET.SubElement(body, "geom", {"class": collision_class, "mesh": f"{part}_convex_{k}", "quat": quat,
                                     "name": f"{body.get('name')}_collision_{k}"})


def _defaults(root: ET.Element, design: GripperDesign, recipe: Recipe) -> None:
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "joint", solreflimit=f"{_num(recipe.limit_timeconst_s)} 1",
                  solimplimit=_fmt(recipe.limit_solimp))
    ET.SubElement(default, "equality", solref=f"{_num(recipe.limit_timeconst_s)} 1", solimp=_fmt(recipe.limit_solimp))
    mu = _num(design.finger_friction_ratio)
    vis = ET.SubElement(default, "default", {"class": "visual"})
    ET.SubElement(vis, "geom", type="mesh", contype="0", conaffinity="0", group="1", rgba="0.85 0.85 0.8 1")
    for name, contype, conaffinity in (("palm_collision", _PALM, _WORLD),
                                       ("finger_0_collision", _FINGER[0], finger_conaffinity(0)),
                                       ("finger_1_collision", _FINGER[1], finger_conaffinity(1))):
        cls = ET.SubElement(default, "default", {"class": name})
        ET.SubElement(cls, "geom", type="mesh", contype=str(contype), conaffinity=str(conaffinity), group="3",
                      friction=f"{mu} 0.005 0.0001", rgba="0.3 0.5 0.8 0.4", margin=_num(recipe.gripper_margin_m))


def _finger(palm: ET.Element, design: GripperDesign, i: int, mech: FingerMechanism, assets: LinkAssets,
            spool: SpoolDynamics, visual: bool) -> None:
    turned = i == 1
    sign = -1.0 if turned else 1.0
    pre = f"finger_{i}"
    props = assets.props
    base = gripper_T_finger(design, i)
    dr = geo.drive(design)
    knuckle = ET.SubElement(palm, "body", name=f"{pre}_knuckle", pos=_fmt(base[:3, 3] * MM))
    _inertial(knuckle, props["knuckle"], turned)
    _geoms(knuckle, "knuckle", assets, turned, visual, "palm_collision")
    parent, offset = knuckle, design.knuckle_length_mm
    damping = design.joint_damping_nmms_per_rad * 1e-3
    for j, link in enumerate(LINKS):
        body = ET.SubElement(parent, "body", name=f"{pre}_{link}", pos=_fmt((0.0, 0.0, offset * MM)))
        _inertial(body, props[link], turned)
        ET.SubElement(body, "joint", name=f"{pre}_{link}_joint", type="hinge", axis=_fmt((0.0, sign, 0.0)),
                      range=f"{_num(mech.q_open_rad[j])} {_num(mech.q_max_rad[j])}", limited="true",
                      stiffness=_num(mech.k_nmm_per_rad[j] * 1e-3),
                      springref=_num(mech.q_open_rad[j] - mech.preload_rad[j]),
                      damping=_num(damping))
        _geoms(body, link, assets, turned, visual, f"{pre}_collision")
        parent, offset = body, design.proximal_length_mm
    carriage = ET.SubElement(knuckle, "body", name=f"{pre}_carriage",
                             pos=_fmt(np.array([sign * dr.carriage_x, 0.0, dr.bearing_z_open]) * MM))
    _inertial(carriage, props["carriage"], turned)
    # the carriage shows where the motor tendon's far end is; it carries no load in the model
    ET.SubElement(carriage, "joint", name=f"{pre}_carriage_joint", type="slide", axis="0 0 -1",
                  range=f"0 {_num(dr.travel_mm * MM)}", limited="true", damping="1")
    _geoms(carriage, "carriage", assets, turned, visual, None)
    spool_xyz = (base @ np.array([*dr.spool_centre, 1.0]))[:3] * MM
    body = ET.SubElement(palm, "body", name=f"{pre}_spool", pos=_fmt(spool_xyz))
    _inertial(body, props["spool"], turned)
    # the unwound stop at 0; winding is bounded only far beyond any closing
    wind_max = 20.0 * mech.full_closing_travel_mm() / design.spool_radius_mm
    ET.SubElement(body, "joint", name=f"{pre}_spool_joint", type="hinge", axis=_fmt((0.0, sign, 0.0)),
                  range=f"0 {_num(wind_max)}", limited="true", armature=_num(spool.inertia_kg_m2),
                  damping=_num(spool.gearbox_damping_nms_per_rad))
    _geoms(body, "spool", assets, turned, visual, None)


def _tendons(root: ET.Element, design: GripperDesign, mechanism: str) -> None:
    tendon = ET.SubElement(root, "tendon")
    kt = design.tendon_stiffness_n_per_mm * 1e3
    ks = design.spring_tendon_stiffness_n_per_mm * 1e3
    rs = design.spool_radius_mm * MM
    o1, o2 = design.open_stops_rad
    for i in (0, 1):
        pre = f"finger_{i}"
        for role, (c1, c2) in tendon_coefficients_m(design, mechanism).items():
            stiffness = kt if role == "tendon" else ks
            # just taut at the open stops: the length there (spool unwound) is c1·o1 + c2·o2
            rest = c1 * o1 + c2 * o2
            band = f"{_num(rest)} {_num(rest + SLACK_BAND_M)}"
            fixed = ET.SubElement(tendon, "fixed", name=f"{pre}_{role}", stiffness=_num(stiffness), springlength=band)
            ET.SubElement(fixed, "joint", joint=f"{pre}_proximal_joint", coef=_num(c1))
            ET.SubElement(fixed, "joint", joint=f"{pre}_distal_joint", coef=_num(c2))
            if role == "tendon":
                ET.SubElement(fixed, "joint", joint=f"{pre}_spool_joint", coef=_num(-rs))
    if mechanism == "coupled":
        o1, o2 = design.open_stops_rad
        ratio = coupled_ratio(design.proximal_pulley_radius_mm, design.coupled_pass_radius_mm,
                              design.distal_pulley_radius_mm)
        equality = ET.SubElement(root, "equality")
        for i in (0, 1):
            ET.SubElement(equality, "joint", name=f"finger_{i}_coupling", joint1=f"finger_{i}_distal_joint",
                          joint2=f"finger_{i}_proximal_joint",
                          polycoef=f"{_num(o2 - ratio * o1)} {_num(ratio)} 0 0 0")  # θ2 = ratio θ1


def _actuators(root: ET.Element, spool: SpoolDynamics) -> None:
    actuator = ET.SubElement(root, "actuator")
    electrical = spool.slope_nms_per_rad - spool.gearbox_damping_nms_per_rad
    lim = _num(spool.torque_limit_nm)
    for i in (0, 1):
        # force = stall · ctrl − (electrical slope) · ω, clipped by the driver; ctrl +1 winds, −1 unwinds
        ET.SubElement(actuator, "general", name=f"finger_{i}_motor", joint=f"finger_{i}_spool_joint",
                      gainprm=_num(spool.stall_torque_nm), biastype="affine", biasprm=f"0 0 {_num(-electrical)}",
                      forcerange=f"-{lim} {lim}", forcelimited="true", ctrlrange="-1 1", ctrllimited="true")


def mjcf_root(design: GripperDesign, *, mechanism: str | None = None, assets: LinkAssets,
              visual: bool = True, recipe: Recipe = DEFAULT_RECIPE) -> ET.Element:
    """The `<mujoco>` element of the gripper (the palm a mocap body at the origin: it moves as posed)."""
    mech_name = mechanism or design.mechanism
    if mech_name not in MECHANISMS:
        raise GeometryError(f"mechanism {mech_name!r} is unknown; choose one of: {', '.join(MECHANISMS)}")
    mech = FingerMechanism.from_design(design, mech_name)
    spool = SpoolDynamics.from_design(design)
    root = ET.Element("mujoco", model=ROBOT_NAME)
    ET.SubElement(root, "compiler", angle="radian", meshdir="meshes", autolimits="true")
    ET.SubElement(root, "option", timestep=_num(recipe.timestep_s), integrator=recipe.integrator,
                  solver=recipe.solver, cone=recipe.cone, impratio=_num(recipe.impratio),
                  noslip_iterations=str(recipe.noslip_iterations), iterations=str(recipe.iterations),
                  tolerance=_num(recipe.tolerance), gravity="0 0 -9.81")
    _defaults(root, design, recipe)
    asset = ET.SubElement(root, "asset")
    for rel in assets.files:
        name = Path(rel).stem
        ET.SubElement(asset, "mesh", name=name, file=Path(rel).name, scale="0.001 0.001 0.001")
    world = ET.SubElement(root, "worldbody")
    palm = ET.SubElement(world, "body", name="palm", mocap="true", pos="0 0 0")
    _inertial(palm, assets.props["palm"], False)
    _geoms(palm, "palm", assets, False, visual, "palm_collision")
    for i in (0, 1):
        _finger(palm, design, i, mech, assets, spool, visual)
    _tendons(root, design, mech_name)
    _actuators(root, spool)
    return root


def mjcf_package_files(design: GripperDesign, resolution: str = "draft", *, mechanism: str | None = None,
                       visual: bool = True, recipe: Recipe = DEFAULT_RECIPE) -> dict[str, bytes]:
    """Every file of the MJCF package (relative path -> bytes): gripper.xml and meshes/*.stl.

    With `visual=False` the CAD part meshes are left out (only the convex collision pieces): the
    simulation does not draw.
    """
    assets = link_assets(design, resolution, visual=visual)
    root = mjcf_root(design, mechanism=mechanism, assets=assets, visual=visual, recipe=recipe)
    ET.indent(root)
    files = dict(assets.files)
    files[MODEL_FILE] = b'<?xml version="1.0"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"
    return files


def write_mjcf_package(design: GripperDesign, out_dir: str | Path, resolution: str = "draft", *,
                       mechanism: str | None = None) -> Path:
    """Write gripper.xml and its meshes under `out_dir` (each file atomically); return the .xml path."""
    out = Path(out_dir)
    for rel, data in mjcf_package_files(design, resolution, mechanism=mechanism).items():
        write_atomic(out / rel, data)
    return out / MODEL_FILE
