"""The Session's physics: one trial or every mechanism side by side, kept as the replay."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import trimesh

from objects.household import HouseholdObject
from studio.design import MECHANISMS, GripperDesign
from studio.errors import StudioError
from studio.sensing_replay import SensorOverlay, sensor_overlay
from studio.session.jobs import CancelFn, FractionFn, check_cancel
from studio.session.replay import Replay, Run, arm_meshes_mm, build_replay
from studio.session.scene import ScenePart
from studio.session.state import design_of
from studio.sim.grasp_start import GraspStart
from studio.sim.trajectory import ENGINES, Trajectory
from studio.sim.trial import run_trial

_TrialSetup = tuple[GripperDesign, HouseholdObject, trimesh.Trimesh, GraspStart | None]


class SimulationPart(ScenePart):
    """Trials of the current design (or of a planned grasp) on the current object, and their replay."""

    @property
    def engine(self) -> str:
        """The physics engine of simulate and compare: "pybullet" (default) or "mujoco"."""
        return self._engine

    @engine.setter
    def engine(self, name: str) -> None:
        if name not in ENGINES:
            raise StudioError(f"engine {name!r} is unknown; choose one of: {', '.join(ENGINES)}")
        self._engine = name

    def simulate(self, trial: str = "close", *, mechanism: str | None = None, seed: int = 0,
                 progress: FractionFn | None = None, cancel: CancelFn | None = None,
                 grasp: int | None = None, verify: bool = False) -> Trajectory:
        """Run one physics trial of the current design on the current object; it becomes the replay.

        Args:
            trial: "close", "lift" or "pick_place" (see studio.sim.trial.run_trial).
            mechanism: tendon network to simulate (default: the design's).
            seed: placement jitter and sensor noise seed.
            progress: called with the fraction done (0..1).
            cancel: polled during the run; True raises JobCancelledError.
            grasp: start from grasp `grasp` of the planned pool (`pool`), on its object as planned,
                with the design the pool was planned with, instead of the approach preset.
            verify: rerun at half the time step; a changed outcome is `marginal`.

        Returns:
            The Trajectory.
        """
        design, obj, mesh, start = self._trial_setup("simulate", grasp)
        traj = run_trial(design, obj, trial, mechanism=mechanism, seed=seed, progress=progress,
                         cancel=cancel, approach=self.approach, start=start, verify=verify, engine=self._engine)
        self._runs = [Run(traj.metadata.get("mechanism", ""), design, mesh, traj, np.zeros(3))]
        self._replay = build_replay(self._runs)
        self._comparison = None
        return traj

    def _trial_setup(self, what: str, grasp: int | None) -> _TrialSetup:
        """(design, object, object mesh in the replay's object frame, GraspStart or None) for a trial."""
        if grasp is None:
            obj = self._require_object(what)
            layout = self.layout()
            assert layout.object_mesh is not None
            return self._design, obj, layout.object_mesh, None
        pool = self._pool
        if pool is None or len(pool) == 0:
            raise StudioError(f"no planned grasp to {what}: plan grasps first")
        start = GraspStart.from_pool(pool, grasp, source="the planned pool")
        obj = self._pool_objects[start.object_name]
        return design_of(pool.metadata.get("design"), self._design), obj, obj.mesh, start

    def compare(self, trial: str = "close", *, seed: int = 0, progress: FractionFn | None = None,
                cancel: CancelFn | None = None, grasp: int | None = None) -> list[dict[str, str]]:
        """Every mechanism on the current object (or from planned grasp `grasp`, see `simulate`), side by
        side along world x; rows of the outcome table."""
        d, obj, mesh, start = self._trial_setup("compare", grasp)
        spacing = d.palm_width_mm + d.link_thickness_mm + 2 * d.distal_length_mm + 60.0
        runs, rows = [], []
        for i, mech in enumerate(MECHANISMS):
            check_cancel(cancel, "the comparison")

            def part_progress(f: float, i: int = i) -> None:
                if progress is not None:
                    progress((i + f) / len(MECHANISMS))

            traj = run_trial(d, obj, trial, mechanism=mech, seed=seed, progress=part_progress, cancel=cancel,
                             approach=self.approach, start=start, engine=self._engine)
            offset = np.array([(i - (len(MECHANISMS) - 1) / 2) * spacing, 0.0, 0.0])
            runs.append(Run(mech, d, mesh, traj, offset))
            rows.append({"mechanism": mech, "outcome": traj.outcome, "reason": traj.reason})
        self._runs = runs
        self._replay = build_replay(runs)
        self._comparison = rows
        return rows

    @property
    def replay(self) -> Replay | None:
        """The last simulation or comparison, ready to replay (None before the first)."""
        return self._replay

    def sensor_overlay(self) -> SensorOverlay | None:
        """The grasp estimator's view of the replay beside the simulator's, frame by frame
        (`studio.sensing_replay.SensorOverlay`; None before a replay or for trials it does not read)."""
        return None if self._replay is None else sensor_overlay(self._replay)

    @staticmethod
    def arm_meshes() -> dict[str, trimesh.Trimesh]:
        """The pick_place arm's link meshes: Trajectory body name ("arm_link1", …) -> mesh in mm
        in that link's URDF frame (the frame the Trajectory poses)."""
        return arm_meshes_mm()

    @property
    def last_trajectory(self) -> Trajectory | None:
        """The Trajectory of the last simulation (the first mechanism's after a comparison)."""
        return self._runs[0].trajectory if self._runs else None

    @property
    def comparison(self) -> list[dict[str, str]] | None:
        return self._comparison

    def export_trajectory(self) -> bytes:
        """The last trajectory as .npz (studio.sim.trajectory format)."""
        traj = self.last_trajectory
        if traj is None:
            raise StudioError("nothing to download yet: run a simulation first")
        with tempfile.TemporaryDirectory() as tmp:
            return traj.save(Path(tmp) / "trajectory.npz").read_bytes()
