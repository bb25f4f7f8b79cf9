"""Where each design field's default comes from: the paper (with its section), derived (from
what) or assumed (with the reason). studio/design.py checks at import that every field has an entry."""

from __future__ import annotations

#: Where each field's default comes from: (kind, note). kind "paper" cites the section, "derived"
#: says from what, "assumed" gives the reason. Every field must have an entry (checked at import).
PROVENANCE: dict[str, tuple[str, str]] = {
    "knuckle_length_mm": ("paper", "§IV: the optimum 34.2 mm; bounds from Table 1"),
    "proximal_length_mm": ("paper", "§IV: the optimum 58.4 mm; bounds from Table 1"),
    "distal_length_mm": ("paper", "§IV: the optimum 44.4 mm; bounds from Table 1"),
    "link_width_mm": ("assumed", "the paper gives no width; 20 mm holds the pin, the magnet and the PCB slot"),
    "link_thickness_mm": ("assumed", "the paper gives no thickness; 18 mm holds the 8.1 mm pulley and its tendon"),
    "palm_width_mm": ("assumed", "the paper gives no palm size; 90 mm leaves 72 mm between the knuckles"),
    "proximal_joint_limit_deg": ("assumed", "the paper gives no stop angle; 90° lets the link wrap a quarter turn"),
    "distal_joint_limit_deg": ("assumed", "the paper gives no stop angle; 90° lets the link wrap a quarter turn"),
    "proximal_open_stop_deg": ("assumed", "the paper gives no open angle; -20° chosen by measurement: from "
                                          "-10° every library object is straddled, and -20° is the widest splay at "
                                          "which all 18 still give their full share of the pool (774 grasps) with "
                                          "the most 3-4-link grasps (docs/verdicts.md)"),
    "distal_open_stop_deg": ("assumed", "the paper gives no open angle; the distal opens to straight on the proximal"),
    "proximal_pulley_radius_mm": ("derived", "1.35 x the distal radius: the paper's regressed pulley ratio (§IV)"),
    "distal_pulley_radius_mm": ("assumed", "the paper gives the ratio, not the radii; 6 mm fits the pin, its wall "
                                           "and the tendon groove"),
    "proximal_spring_nmm_per_rad": ("assumed", "the paper uses spiral springs (§II) without a rate"),
    "distal_spring_nmm_per_rad": ("derived", "k2 = k1 (r2/r1)^2, so that r1²/k1 = r2²/k2: equal branch travel"),
    "proximal_spring_preload_deg": ("assumed", "no preload in the paper; 10° keeps the link on its open stop"),
    "distal_spring_preload_deg": ("assumed", "no preload in the paper; 10° keeps the link on its open stop"),
    "spool_radius_mm": ("assumed", "§IV mentions a pulley on the output shaft, not its size"),
    "joint_damping_nmms_per_rad": ("assumed", "simulation damping of the printed joints; not in the paper"),
    "motor_stall_torque_nm": ("paper", "§IV: maximum rated stall torque 0.0125 N·m"),
    "motor_rated_torque_nm": ("paper", "§IV: maximum rated output torque 0.00569 N·m"),
    "motor_no_load_speed_rpm": ("paper", "§IV: 1200 rpm"),
    "motor_gear_ratio": ("paper", "§IV: built-in 100:1 gearbox"),
    "gearbox_efficiency_ratio": ("assumed", "not in the paper; typical of a small spur gearbox (0.5-0.7)"),
    "motor_rating_side": ("assumed", "the paper does not say which shaft its ratings are for; motor-shaft figures "
                                     "are the reading that is consistent with a 50 g motor (see the field's help)"),
    "motor_mass_g": ("paper", "§IV: motor and gearbox 50 g"),
    "motor_stall_current_a": ("assumed", "not in the paper; typical of a 6 V micro gearmotor"),
    "motor_shaft_diameter_mm": ("assumed", "not in the paper; the common 3 mm D-shaft of micro gearmotors"),
    "tendon_force_limit_n": ("assumed", "a driver current limit, so that a thin bottle is not crushed; not in the "
                                        "paper"),
    "tendon_diameter_mm": ("assumed", "not in the paper; a 0.8 mm braided line"),
    "tendon_stiffness_n_per_mm": ("assumed", "simulation stiffness of a braided line of the finger's length"),
    "mechanism": ("paper", "§II, Fig. 5-7: the movable pulley is the paper's proposed network"),
    "spring_tendon_stiffness_n_per_mm": ("assumed", "§II eq. 5 adds a linear spring without a value"),
    "coupled_pass_radius_mm": ("paper", "§II eq. 9: r_j² = 0 decouples the torque-force relation"),
    "finger_friction_ratio": ("assumed", "§III-A uses μs without a value; 0.8 for a rubber-padded finger"),
    "sensor_resolution_bits": ("assumed", "§IV: hall-effect absolute sensors, model not given; a 12-bit encoder IC"),
    "sensor_noise_deg": ("assumed", "not in the paper; typical of a 12-bit magnetic encoder"),
    "sensor_rate_hz": ("assumed", "not in the paper; a typical polling rate"),
    "magnet_diameter_mm": ("assumed", "§IV: 'a small permanent magnet'; a 4 mm diametral disc"),
    "magnet_thickness_mm": ("assumed", "§IV: 'a small permanent magnet'; a 2 mm disc"),
    "pin_diameter_mm": ("assumed", "not in the paper; 3 mm steel dowel pins"),
    "print_clearance_mm": ("assumed", "a usual FDM clearance for turning fits"),
    "min_wall_mm": ("assumed", "three 0.4 mm perimeters"),
    "pla_density_g_per_cm3": ("derived", "§IV prints in PLA; its datasheet density"),
    "infill_ratio": ("assumed", "a usual infill for functional parts"),
    "shell_thickness_mm": ("assumed", "three 0.4 mm perimeters"),
    "bed_x_mm": ("assumed", "a common 220 x 220 x 250 mm printer"),
    "bed_y_mm": ("assumed", "a common 220 x 220 x 250 mm printer"),
    "bed_z_mm": ("assumed", "a common 220 x 220 x 250 mm printer"),
}
SOURCES: tuple[str, ...] = ("paper", "derived", "assumed")
