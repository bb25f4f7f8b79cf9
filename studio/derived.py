"""Derived quantities of a design: pulley and closing ratios, travel, stall forces, ejection verdict.

Units as in the design (mm, deg, N, N·mm). Used by `studio design show` and the studio readout.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from studio.design import GripperDesign
from studio.mechanism import FingerMechanism, MotorModel
from studio.planar import ejection_verdict


def derive(design: GripperDesign, *, with_ejection: bool = True) -> dict[str, Any]:
    """Everything `design show` prints beside the design, as plain numbers and strings."""
    mech = FingerMechanism.from_design(design)
    motor = MotorModel.from_design(design)
    f_stall = motor.max_force_n
    tau_stall = mech.joint_torques_nmm(f_stall)
    q_open = np.array(design.open_stops_rad)
    tip_net = tau_stall[1] - mech.spring_torques_nmm(q_open)[1]
    out: dict[str, Any] = {
        "mechanism": mech.name,
        "pulley_ratio": design.pulley_ratio,
        "free_closing_ratio": mech.free_closing_ratio(),
        "springs_tuned_for_equal_travel": math.isclose(
            design.proximal_pulley_radius_mm**2 / design.proximal_spring_nmm_per_rad,
            design.distal_pulley_radius_mm**2 / design.distal_spring_nmm_per_rad, rel_tol=0.02),
        "full_closing_travel_mm": mech.full_closing_travel_mm(),
        "motor_stall_force_n": motor.stall_force_n,
        "stall_tendon_force_n": f_stall,
        "force_limited_by": "driver limit" if motor.force_limit_n < motor.stall_force_n else "motor stall",
        "stall_torque_proximal_nmm": float(tau_stall[0]),
        "stall_torque_distal_nmm": float(tau_stall[1]),
        "no_load_tendon_speed_mm_s": motor.no_load_tendon_speed_mm_s,
        "free_closing_time_s": mech.full_closing_travel_mm() / motor.no_load_tendon_speed_mm_s,
        "fingertip_force_n": max(float(tip_net), 0.0) / design.distal_length_mm,
        "finger_length_mm": design.knuckle_length_mm + design.proximal_length_mm + design.distal_length_mm,
        "distal_preload_effective_deg": math.degrees(mech.preload_rad[1]),
    }
    if with_ejection:
        v = ejection_verdict(design)
        out["ejection"] = {
            "object": v.object_name, "verdict": v.verdict, "reason": v.reason,
            "contacts": list(v.contacts), "proximal_force_n": v.proximal_force_n,
            "distal_force_n": v.distal_force_n,
        }
    return out


def format_derived(values: dict[str, Any]) -> str:
    lines = [
        f"mechanism                 {values['mechanism']}",
        f"pulley ratio r1/r2        {values['pulley_ratio']:.3f}   (paper: 1.35)",
        f"free-closing dq2/dq1      {values['free_closing_ratio']:.3f}"
        + ("   (springs tuned: r1²/k1 = r2²/k2)" if values["springs_tuned_for_equal_travel"] else ""),
        f"tendon travel to close    {values['full_closing_travel_mm']:.2f} mm",
        f"stall tendon force        {values['stall_tendon_force_n']:.1f} N   ({values['force_limited_by']}; "
        f"motor alone {values['motor_stall_force_n']:.1f} N)",
        f"stall torque proximal     {values['stall_torque_proximal_nmm']:.1f} N·mm",
        f"stall torque distal       {values['stall_torque_distal_nmm']:.1f} N·mm",
        f"free closing time         {values['free_closing_time_s']:.2f} s at no-load speed",
        f"fingertip force (open)    {values['fingertip_force_n']:.2f} N",
        f"finger length             {values['finger_length_mm']:.1f} mm",
    ]
    if "ejection" in values:
        e = values["ejection"]
        forces = ""
        if e["proximal_force_n"] is not None:
            forces = f" (F1 {e['proximal_force_n']:.2f} N, F2 {e['distal_force_n']:.2f} N)"
        lines.append(f"ejection risk             {e['verdict']} on {e['object']}: {e['reason']}{forces}")
    return "\n".join(lines)
