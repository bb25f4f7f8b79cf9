"""What the studio shows of a Session's results: Markdown readouts and plot series (no state)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TypedDict

import numpy as np
import trimesh

from studio.detection import sensor_view, true_contacts
from studio.grasp.pool import GraspPool
from studio.optimise import AnnealResult
from studio.sim.trajectory import Trajectory

Series = dict[str, tuple[list[str], np.ndarray]]


class PartRow(TypedDict):
    """One printed part's row of the printability table."""

    part: str
    count: int
    mass_g: float
    fits_bed: bool
    size_mm: tuple[float, float, float]
    ok: bool


class Printability(TypedDict):
    """Print checks of a design (cad.check): per part, the total PLA mass, bed fit, plates, warnings."""

    parts: list[PartRow]
    total_mass_g: float
    fits_bed: bool
    plates: int
    warnings: list[str]


@dataclass(frozen=True, eq=False)
class GraspView:
    """One planned grasp as the view shows it: the object at the origin, the gripper posed on it."""

    index: int
    object_name: str
    object_mesh: trimesh.Trimesh
    world_T_gripper: np.ndarray  # object frame (mm)
    poses: dict[str, np.ndarray]  # gripper_T_instance at the grasp's final joint angles
    contact_points_mm: np.ndarray  # (k, 3) object frame
    contact_normals: np.ndarray  # (k, 3) inward
    volume: float
    epsilon: float
    force_closure: bool


def trajectory_series(traj: Trajectory) -> Series:
    """The studio's plots of one trial: title -> (series labels, (T, S) values) against `traj.t_s`."""
    links = [f"finger {i} {j}" for i in (0, 1) for j in ("proximal", "distal")]
    T = len(traj.t_s)
    return {
        "Joint angles [deg]": (links, np.degrees(np.asarray(traj.q_rad).reshape(T, 4))),
        "Tendon force [N]": (["finger 0", "finger 1"], np.asarray(traj.tendon_force_n).reshape(T, 2)),
        "Contact force [N]": (links, np.asarray(traj.contact_force_n).reshape(T, 4)),
        "Hall sensors [deg]": (links, np.degrees(np.asarray(traj.sensor_q_rad).reshape(T, 4))),
    } | _sensor_contact_series(traj, links)


def _sensor_contact_series(traj: Trajectory, links: list[str]) -> Series:
    """Per link, 1 while it touches: the simulator's truth and the grasp estimator's belief."""
    view = sensor_view(traj)
    if view is None:
        return {}
    T = len(traj.t_s)
    truth, belief = true_contacts(traj).reshape(T, 4), view[1].reshape(T, 4)
    labels = [f"{n} {who}" for n in links for who in ("simulator", "sensors")]
    return {"Contacts: simulator vs sensors": (labels, np.stack([truth, belief], axis=2).reshape(T, 8) * 1.0)}


#: The verdict's deciding numbers as the readout names them (studio.sim.outcome.Evidence).
_NUMBER_LABELS = {"squeeze_n_finger_0": "squeeze finger 0 [N]", "squeeze_n_finger_1": "squeeze finger 1 [N]",
                  "approach_displacement_mm": "moved along the approach (+ away from the palm) [mm]",
                  "displacement_mm": "moved [mm]", "contact_lost_s": "contact lost at [s]",
                  "lifted_mm": "lifted [mm]", "slip_mm": "slip in the palm [mm]"}


def format_outcome(traj: Trajectory) -> str:
    """Markdown: the outcome of one trial, its reason and its scalar results."""
    meta = traj.metadata
    head = (f"**{traj.outcome}** — {meta.get('trial', '?')} trial, {meta.get('mechanism', '?')}, "
            f"{meta.get('object', '?')}")
    numbers = (meta.get("verdict") or {}).get("numbers") or {}
    shown = [f"{_NUMBER_LABELS[k]} {v:.3g}" for k, v in numbers.items() if v is not None and k in _NUMBER_LABELS]
    decided = ("\n\n*decided by:* " + ", ".join(shown)) if shown else ""
    check = meta.get("verify")
    if check:
        decided += "\n\n*checked at half the time step:* " + " / ".join(check.get("outcomes", []))
    grasp = meta.get("grasp")
    # the Grasps tab counts grasps from 1; the pool (and `--grasp POOL.npz:K`) from 0
    start = (f"\n\n*from planned grasp {grasp['index'] + 1}* (pool index {grasp['index']}; planner: "
             f"{', '.join(grasp['planned_links'])})" if grasp else "")
    metrics = ", ".join(f"{k} {v:.3g}" for k, v in traj.metrics.items()
                        if isinstance(v, int | float) and k not in numbers)
    return (f"{head}\n\n{traj.reason}{decided}{start}" + (f"\n\n<small>{metrics}</small>" if metrics else "")
            + _sensor_verdict(traj))


def _sensor_verdict(traj: Trajectory) -> str:
    """Markdown: what the gripper's own sensors (the grasp estimator) make of the trial."""
    view = sensor_view(traj)
    if view is None:
        return ""
    v = view[0]
    agree = {True: "agrees with the simulator", False: "**disagrees** with the simulator", None: "not scored"}
    width = f", width {v['width_mm']:.0f} mm" if v["width_mm"] is not None else ""
    return f"\n\nSensors say **{v['outcome']}** ({agree[v['agrees']]}{width}): {v['reason']}"


def format_grasp(view: GraspView, pool: GraspPool) -> str:
    """Markdown: one grasp's quality and the pool's Q with its per-object summary."""
    fc = "force closure" if view.force_closure else "not force-closed"
    lines = [f"**Grasp {view.index + 1} of {len(pool)}** on {view.object_name}: {len(view.contact_points_mm)} "
             f"contacts, {fc}; volume **{view.volume:.4g}**, epsilon **{view.epsilon:.4g}**", "",
             f"Pool Q = Σ force-closed volumes = **{pool.total_quality():.4g}**", "",
             "| object | grasps | force-closed | mean volume | mean ε | Q |", "|---|---|---|---|---|---|"]
    # names with spaces, so that a long one wraps and the table fits the panel
    lines += [f"| {r.name.replace('_', ' ')} | {r.num_grasps} | {100 * r.force_closed_ratio:.0f}% | "
              f"{r.volume_mean:.3g} | {r.epsilon_mean:.3g} | {r.quality:.3g} |" for r in pool.summary()]
    return "\n".join(lines)


def format_optimum(result: AnnealResult) -> str:
    """Markdown: the best link lengths and Q of an annealing run, beside the seed's."""
    rows = ["| field | seed | best |", "|---|---|---|"]
    for name in result.fields:
        seed, best = getattr(result.seed_design, name), getattr(result.best_design, name)
        rows.append(f"| {name} | {seed:.1f} | **{best:.1f}** |")
    return (f"Best Q **{result.best_quality:.4g}** (seed {result.seed_quality:.4g}) after {result.iterations} "
            f"iterations, {result.num_evaluations} evaluations in {result.seconds:.1f} s.\n\n" + "\n".join(rows))


def format_comparison(rows: list[dict[str, str]]) -> str:
    """Markdown table of a comparison (mechanism, outcome, reason)."""
    lines = ["| mechanism | outcome | reason |", "|---|---|---|"]
    lines += [f"| {r['mechanism']} | **{r['outcome']}** | {r['reason']} |" for r in rows]
    return "\n".join(lines)


def format_readout(derived: Mapping[str, object], printability: Printability) -> str:
    """Markdown for the readout panel (derived quantities, then printability)."""
    found = derived.get("ejection")
    e: Mapping[str, object] = found if isinstance(found, Mapping) else {}
    lines = [
        "| quantity | value |",
        "|---|---|",
        f"| pulley ratio r₁/r₂ | {derived['pulley_ratio']:.3f} (paper 1.35) |",
        f"| free-closing dq₂/dq₁ | {derived['free_closing_ratio']:.3f} |",
        f"| stall tendon force | {derived['stall_tendon_force_n']:.1f} N ({derived['force_limited_by']}) |",
        f"| stall torque prox / dist | {derived['stall_torque_proximal_nmm']:.0f} / "
        f"{derived['stall_torque_distal_nmm']:.0f} N·mm |",
        f"| free closing time | {derived['free_closing_time_s']:.2f} s |",
        f"| ejection risk ({e.get('object', 'reference object')}) | **{e.get('verdict', '-')}** |",
        f"| PLA mass | {printability['total_mass_g']:.0f} g |",
        f"| fits the bed | {_plates_text(printability)} |",
    ]
    if e.get("reason"):
        lines.append(f"\nEjection check: {e['reason']}.")
    for w in printability.get("warnings", []):
        lines.append(f"\n⚠ {w}")
    return "\n".join(lines)


def _plates_text(printability: Printability) -> str:
    if not printability["fits_bed"]:
        return "**no**"
    n = printability.get("plates", 1)
    return "yes" if n == 1 else f"yes, on {n} plates"
