"""The MJCF package: loads in MuJoCo with the design's stops, springs, masses and tendon moment arms."""

from __future__ import annotations

import io
import math
import zipfile

import mujoco
import numpy as np
import pytest

from cad.export import export_zip_bytes
from cad.mjcf import write_mjcf_package
from cad.part import build_parts
from cad.urdf import mass_properties
from studio.cli import main
from studio.design import MECHANISMS, GripperDesign
from studio.mechanism import FingerMechanism

DESIGN = GripperDesign(proximal_joint_limit_deg=100.0, distal_joint_limit_deg=80.0, knuckle_length_mm=30.0,
                       coupled_pass_radius_mm=2.0)
FINGER_JOINTS = [f"finger_{i}_{link}_joint" for i in (0, 1) for link in ("proximal", "distal")]


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    out = {}
    for mech in MECHANISMS:
        path = write_mjcf_package(DESIGN, tmp_path_factory.mktemp(mech), mechanism=mech)
        out[mech] = mujoco.MjModel.from_xml_path(str(path))
    return out


def _jid(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)


def _moments(model, tendon):
    """∂L/∂q of a tendon for (proximal, distal, spool) of finger 0, from MuJoCo's own kinematics."""
    data = mujoco.MjData(model)
    mujoco.mj_fwdPosition(model, data)
    t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, tendon)
    dense = np.zeros((model.ntendon, model.nv))
    mujoco.mju_sparse2dense(dense, data.ten_J, model.ten_J_rownnz, model.ten_J_rowadr, model.ten_J_colind)
    J = dense[t]
    return [J[model.jnt_dofadr[_jid(model, f"finger_0_{j}_joint")]] for j in ("proximal", "distal", "spool")]


def test_the_file_is_in_radians_and_loads_for_every_mechanism(models, tmp_path):
    path = write_mjcf_package(DESIGN, tmp_path)
    assert 'angle="radian"' in path.read_text()
    assert set(models) == set(MECHANISMS)
    for model in models.values():
        assert model.nu == 2 and model.njnt >= 8


@pytest.mark.parametrize("mech", MECHANISMS)
def test_joint_stops_and_spiral_springs_are_the_designs(models, mech):
    model = models[mech]
    fm = FingerMechanism.from_design(DESIGN, mech)
    for name in FINGER_JOINTS:
        j = _jid(model, name)
        k = 0 if "proximal" in name else 1
        assert model.jnt_limited[j]
        # from the open stop (the URDF's lower limit) to the flexion stop; the spring has its preload there
        assert model.jnt_range[j] == pytest.approx((fm.q_open_rad[k], fm.q_max_rad[k]))
        assert model.jnt_stiffness[j] == pytest.approx(fm.k_nmm_per_rad[k] * 1e-3)
        assert model.qpos_spring[model.jnt_qposadr[j]] == pytest.approx(fm.q_open_rad[k] - fm.preload_rad[k])
    assert fm.q_open_rad == pytest.approx(DESIGN.open_stops_rad)
    assert fm.q_max_rad == pytest.approx((math.radians(100.0), math.radians(80.0)))


def test_movable_pulley_moment_arms_are_the_pulley_radii_halved(models):
    d1, d2 = _moments(models["movable_pulley"], "finger_0_tendon")[:2]
    assert (d1, d2) == pytest.approx((DESIGN.proximal_pulley_radius_mm * 5e-4, DESIGN.distal_pulley_radius_mm * 5e-4))


def test_sequential_moment_arms_are_the_full_pulley_radii(models):
    d1, d2, ds = _moments(models["sequential"], "finger_0_tendon")
    assert (d1, d2) == pytest.approx((DESIGN.proximal_pulley_radius_mm * 1e-3, DESIGN.distal_pulley_radius_mm * 1e-3))
    assert ds == pytest.approx(-DESIGN.spool_radius_mm * 1e-3)


def test_coupled_network_splits_the_force_and_ties_the_joints_by_the_paper_ratio(models):
    model = models["coupled"]
    r1, r12, r2 = DESIGN.proximal_pulley_radius_mm, DESIGN.coupled_pass_radius_mm, DESIGN.distal_pulley_radius_mm
    d1, d2 = _moments(model, "finger_0_tendon")[:2]
    assert (d1, d2) == pytest.approx(((r1 + r12) * 5e-4, r2 * 5e-4))
    eq = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, "finger_0_coupling")
    assert model.eq_data[eq][1] == pytest.approx((r1 - r12) / r2)


def test_spring_tendon_moves_tension_from_the_second_branch_onto_the_first(models):
    model = models["spring_tendon"]
    r1, r12, r2 = DESIGN.proximal_pulley_radius_mm, DESIGN.coupled_pass_radius_mm, DESIGN.distal_pulley_radius_mm
    assert _moments(model, "finger_0_tendon")[:2] == pytest.approx((r12 * 1e-3, r2 * 1e-3))
    assert _moments(model, "finger_0_spring_branch")[:2] == pytest.approx(((r1 - r12) * 1e-3, -r2 * 1e-3))
    t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, "finger_0_spring_branch")
    assert model.tendon_stiffness[t] == pytest.approx(DESIGN.spring_tendon_stiffness_n_per_mm * 1e3)


def test_body_masses_are_the_printed_pla_parts(models):
    model = models["movable_pulley"]
    parts = build_parts(DESIGN, "draft")
    for i in (0, 1):
        for part in ("knuckle", "proximal", "distal", "carriage", "spool"):
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"finger_{i}_{part}")
            assert model.body_mass[b] == pytest.approx(mass_properties(parts[part], DESIGN).mass_kg, rel=1e-6)
    palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "palm")
    assert model.body_mass[palm] == pytest.approx(mass_properties(parts["palm"], DESIGN).mass_kg, rel=1e-6)


def _close_free_air(model, blocked_proximal_rad=None, seconds=3.0):
    """Motor on for `seconds`; optionally the proximal stop moved to `blocked_proximal_rad` (a contact).

    Contacts are off: closed together in free air the two fingertips would meet in the middle."""
    model = model.__copy__()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    if blocked_proximal_rad is not None:
        for i in (0, 1):
            model.jnt_range[_jid(model, f"finger_{i}_proximal_joint")] = (0.0, blocked_proximal_rad)
    data = mujoco.MjData(model)
    data.ctrl[:] = 1.0
    mujoco.mj_step(model, data, nstep=int(seconds / model.opt.timestep))
    return [data.qpos[model.jnt_qposadr[_jid(model, f"finger_0_{j}_joint")]] for j in ("proximal", "distal")]


def test_movable_pulley_one_blocked_joint_lets_the_other_close_to_its_stop(models):
    model = models["movable_pulley"]
    q1_free, q2_free = _close_free_air(model)
    q1, q2 = _close_free_air(model, blocked_proximal_rad=0.2)
    assert q1 == pytest.approx(0.2, abs=0.03)
    assert q1_free == pytest.approx(math.radians(100.0), abs=0.05)
    # the distal takes the travel the proximal cannot: it reaches its own stop
    assert q2 == pytest.approx(math.radians(80.0), abs=0.05)
    assert q1_free > 0.5 and q2_free > 0.5


def test_coupled_network_one_blocked_joint_stops_the_other_too(models):
    model = models["coupled"]
    ratio = (DESIGN.proximal_pulley_radius_mm - DESIGN.coupled_pass_radius_mm) / DESIGN.distal_pulley_radius_mm
    o1, o2 = DESIGN.open_stops_rad
    q1, q2 = _close_free_air(model, blocked_proximal_rad=0.2)
    assert q1 == pytest.approx(0.2, abs=0.03)
    # the ratio holds on the flexion from the open stops (paper eq. 4)
    assert q2 - o2 == pytest.approx(ratio * (q1 - o1), abs=0.05)


def test_zip_bundle_and_export_command_hold_the_mjcf(tmp_path):
    with zipfile.ZipFile(io.BytesIO(export_zip_bytes(DESIGN, "draft"))) as z:
        names = set(z.namelist())
    assert "mjcf/gripper.xml" in names and any(n.startswith("mjcf/meshes/") for n in names)
    assert main(["export", "--out", str(tmp_path), "--format", "mjcf", "--resolution", "draft"]) == 0
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "mjcf" / "gripper.xml"))
    assert np.isfinite(model.body_mass).all()
