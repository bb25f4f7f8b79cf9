"""What the gripper's own sensors would have read during a recorded trial (the estimator's input).

From a `Trajectory`: the joint encoder readings (as recorded, or re-read from the true angles by
another `HallEncoder` for a sensor sweep), the motor current, and the spool angle. The spool angle
is not recorded as such: the trajectory's carriage travel is the wound tendon minus its stretch
(`FingerDrive.carriage_mm`), so the wound length is carriage + tension / tendon stiffness, and the
angle that length over the spool radius. It is then read through the gearmotor's own encoder
(`MOTOR_ENCODER_COUNTS_PER_TURN` on the motor shaft, times the gear ratio at the spool).
"""

from __future__ import annotations

import math

import numpy as np

from studio.design import GripperDesign, design_from_mapping
from studio.sensing import EstimatorParams, GripperSignals
from studio.sensors import HallEncoder
from studio.sim.trajectory import Trajectory

#: Counts per motor-shaft turn of the gearmotor's magnetic encoder (the usual 12 CPR disc of a
#: micro gearmotor, counted on both edges of both channels).
MOTOR_ENCODER_COUNTS_PER_TURN = 12


def trajectory_design(traj: Trajectory) -> GripperDesign:
    """The design a trajectory was simulated with (from its metadata)."""
    return design_from_mapping(traj.metadata["design"], source="trajectory metadata")


def spool_angle_rad(traj: Trajectory, design: GripperDesign) -> np.ndarray:
    """(T, 2) spool angle from the recorded tendon state, quantised to the motor encoder's counts."""
    wound_mm = traj.carriage_mm + traj.tendon_force_n / design.tendon_stiffness_n_per_mm
    angle = wound_mm / design.spool_radius_mm
    count_rad = 2 * math.pi / (MOTOR_ENCODER_COUNTS_PER_TURN * design.motor_gear_ratio)
    return np.floor(angle / count_rad + 0.5) * count_rad


def signals_from_trajectory(traj: Trajectory, encoder: HallEncoder | None = None, seed: int | None = None,
                            design: GripperDesign | None = None) -> GripperSignals:
    """The sensor readings of a trial: as recorded, or (with `encoder`) re-read from the true angles.

    Args:
        traj: the recorded trial.
        encoder: another joint encoder to read the true angles with (a sensor sweep); None keeps the
            trajectory's recorded `sensor_q_rad`.
        seed: the re-reading's noise seed (default: the trial's seed).
        design: the trial's design (default: from the trajectory's metadata).
    """
    design = design or trajectory_design(traj)
    q = traj.sensor_q_rad
    if encoder is not None:
        s = int(traj.metadata.get("seed", 0)) if seed is None else int(seed)
        q = encoder.hold(traj.t_s, traj.q_rad.reshape(len(traj.t_s), 4), seed=s).reshape(-1, 2, 2)
    return GripperSignals(traj.t_s, q, traj.motor_current_a, spool_angle_rad(traj, design))


def estimator_for(traj: Trajectory, design: GripperDesign | None = None) -> EstimatorParams:
    """The estimator of the trial's design and mechanism, ticking at the trajectory's record period."""
    design = design or trajectory_design(traj)
    tick = float(traj.metadata.get("record_period_s", np.median(np.diff(traj.t_s)) if len(traj.t_s) > 1 else 0.01))
    return EstimatorParams.from_design(design, traj.metadata.get("mechanism"), tick_s=tick)
