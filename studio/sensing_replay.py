"""The grasp estimator's view of a replay, frame by frame, beside the simulator's truth (for the 3-D view).

For every trial of a `Replay` that the estimator reads (close and lift): per link and per replay
frame, where the estimator puts the link's contact (`studio.sensing.contact_points_mm` at that
frame's encoder readings, posed by the palm's replay pose) and whether it believes the link
touches; where the simulator's contact is and whether the link truly touches; the line between
the two fingers' estimated contacts once the estimator has decided the grasp, with the width it
estimated; and a readout: the estimator's verdict against the simulator's and the detection
figures of the trial (per-link precision and recall, delay, width error). World frame, mm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from studio.detection import LINK_NAMES, close_end_index, score_run, summarise, true_contacts, true_width
from studio.sensing import contact_points_mm

#: Trials the estimator reads (pick_place moves the arm: its closing is not the estimator's trace).
READ_TRIALS = ("close", "lift")


@dataclass(frozen=True, eq=False)
class SensorOverlay:
    """Per replay frame (T) and marker (M = 4 links per read trial), world positions in mm.

    Attributes:
        t_s: (T,) the replay's frame times.
        names: M marker names, "finger_0_distal" (or "coupled/finger_0_distal" side by side).
        estimated_mm: (T, M, 3) the estimator's contact point of each link.
        estimated_on: (T, M) whether the estimator believes the link touches.
        truth_mm: (T, M, 3) the simulator's contact point (NaN while the link touches nothing).
        truth_on: (T, M) whether the link truly touches (the trial's contact threshold).
        width_mm: (T, R, 2, 3) per read trial, the segment between the fingers' estimated contacts
            from the estimator's grasp decision on (NaN before it, or when it saw no grasp).
        width_text: R labels ("sensors: width 62 mm (simulator 58 mm)").
        readout: markdown, one section per read trial.
    """

    t_s: np.ndarray
    names: list[str]
    estimated_mm: np.ndarray
    estimated_on: np.ndarray
    truth_mm: np.ndarray
    truth_on: np.ndarray
    width_mm: np.ndarray
    width_text: list[str]
    readout: str

    def frame_at(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, len(self.t_s) - 1))


def _rotations(wxyz: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation matrices of (T, 4) wxyz quaternions."""
    w, x, y, z = (np.asarray(wxyz, dtype=float)[:, c] for c in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1)], axis=1)


def _frames(n_replay: int, n_traj: int) -> np.ndarray:
    """The trajectory sample of each replay frame (a shorter trial holds its last sample, as the replay does)."""
    return np.minimum(np.arange(n_replay), n_traj - 1)


def sensor_overlay(replay: Any) -> SensorOverlay | None:
    """The estimator's view of every read trial of `replay` (a `studio.session.Replay`); None if none is read."""
    T = len(replay.t_s)
    names: list[str] = []
    est_mm, est_on, tru_mm, tru_on, widths, texts, sections = [], [], [], [], [], [], []
    palms = [n for n, key in enumerate(replay.keys) if key == "palm" or key.endswith("/palm")]  # one per run
    for traj, b in zip(replay.trajectories, palms, strict=False):
        if traj.metadata.get("trial") not in READ_TRIALS:
            continue
        prefix = replay.keys[b][:-len("palm")]
        label = prefix.rstrip("/")
        score, run = score_run(traj)
        k = _frames(T, len(traj.t_s))
        R = _rotations(replay.wxyz[:, b])  # (T, 3, 3) world_R_palm
        origin = replay.positions_mm[:, b]  # (T, 3), with the side-by-side offset
        shift = origin - np.asarray(traj.positions_m[k, traj.body_index("palm")], dtype=float) * 1e3
        planar = np.stack([contact_points_mm(run.params, traj.sensor_q_rad[n]) for n in k])  # (T, 2, 2, 2)
        local = np.stack([planar[..., 0], np.zeros(planar.shape[:-1]), planar[..., 1]], axis=-1)
        world = origin[:, None, None, :] + np.einsum("tab,tijb->tija", R, local)  # (T, 2, 2, 3)
        est_mm.append(world.reshape(T, 4, 3))
        est_on.append(run.contacts[k].reshape(T, 4))
        truth = true_contacts(traj)[k].reshape(T, 4)
        tru_on.append(truth)
        pts = np.asarray(traj.contact_point_m, dtype=float)[k].reshape(T, 4, 3) * 1e3 + shift[:, None, :]
        tru_mm.append(np.where(truth[..., None], pts, np.nan))
        names += [prefix + n for n in LINK_NAMES]
        widths.append(_width_segments(run.estimate, traj, world, k))
        end = close_end_index(traj)
        w_true, _ = true_width(traj, end, true_contacts(traj)[end])
        texts.append(_width_text(run.estimate.width_mm, w_true, label))
        sections.append(_readout(score, run.estimate, label))
    if not names:
        return None
    return SensorOverlay(np.asarray(replay.t_s, dtype=float), names, np.concatenate(est_mm, axis=1),
                         np.concatenate(est_on, axis=1), np.concatenate(tru_mm, axis=1),
                         np.concatenate(tru_on, axis=1), np.stack(widths, axis=1), texts, "\n\n".join(sections))


def _width_segments(estimate: Any, traj: Any, world: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(T, 2, 3): the fingers' mean estimated contact points over the links in contact at the grasp
    decision, from that decision until a slip (NaN otherwise)."""
    out = np.full((len(k), 2, 3), np.nan)
    if not math.isfinite(estimate.width_mm):
        return out
    t = np.asarray(traj.t_s, dtype=float)[k]
    end = estimate.slip_t_s if math.isfinite(estimate.slip_t_s) else math.inf
    shown = (t >= estimate.grasp_t_s) & (t < end)
    touching = np.asarray(estimate.contact_at_grasp, dtype=bool)
    for i in range(2):
        out[shown, i] = world[shown, i][:, touching[i]].mean(axis=1)
    return out


def _width_text(width_mm: float, true_mm: float, label: str) -> str:
    head = f"{label}: " if label else ""
    if not math.isfinite(width_mm):
        return f"{head}sensors: no width (no grasp seen)"
    truth = f" (simulator {true_mm:.0f} mm)" if math.isfinite(true_mm) else ""
    return f"{head}sensors: width {width_mm:.0f} mm{truth}"


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.0f} %"


def _readout(score: Any, estimate: Any, label: str) -> str:
    """Markdown: the estimator's verdict against the simulator's and this trial's detection figures."""
    rep = summarise([score])
    verdict = ("agrees" if score.agrees else "**disagrees**") if score.truth is not None else "not scored"
    head = f"**Sensors vs simulator{' — ' + label if label else ''}**: sensors say **{estimate.outcome}**, " \
           f"simulator **{score.sim_outcome}** ({verdict})"
    rows = ["| link | precision | recall | per tick P / R |", "|---|---|---|---|"]
    for name in LINK_NAMES:
        s = rep.links[name]
        if not s["true_contacts"] and s["precision"] is None and s["sample_precision"] is None:
            continue
        rows.append(f"| {name.replace('_', ' ')} | {_pct(s['precision'])} | {_pct(s['recall'])} | "
                    f"{_pct(s['sample_precision'])} / {_pct(s['sample_recall'])} |")
    if len(rows) == 2:
        rows.append("| (no link touched, none believed) | – | – | – |")
    delay = rep.delay_ms["median"]
    werr = score.width_error_mm
    figures = (f"detection delay {'–' if delay is None else f'{delay:.0f} ms'} (median); width error "
               f"{f'{werr:+.1f} mm' if math.isfinite(werr) else '–'}")
    return "\n".join([head, "", *rows, "", figures])
