"""The scripted API of Gripper Studio: what a script, a notebook or a batch export needs, in one import.

    from studio import api

    design = api.GripperDesign(proximal_length_mm=60.0)
    pool = api.build_pool(design, ["tennis_ball", "mug"], per_object=5)
    print(pool.total_quality())

Every name here is documented where it is defined; docs/api.md walks through them and the
scripts in examples/ use them. Names outside `__all__` (and modules not listed here) may change
without notice. Importing this module loads the whole studio, pybullet included.
"""

from __future__ import annotations

from cad.export import FORMATS, export_3mf_plates, export_all, export_stl_bytes, export_zip_bytes
from cad.part import PART_NAMES, build_parts
from objects.importer import import_mesh
from objects.library import get_object, list_objects, object_names
from studio.batch import Sweep, SweepResult, load_sweep, parse_sweep, run_sweep
from studio.derived import derive
from studio.design import FIELD_SPECS, MECHANISMS, GripperDesign, load_design
from studio.engine import make_runner
from studio.errors import (
    DesignError,
    GeometryError,
    GraspError,
    JobCancelledError,
    ObjectError,
    SimulationError,
    StudioError,
)
from studio.grasp.planner import Grasp, plan_grasps
from studio.grasp.pool import GraspPool, build_pool
from studio.grasp.quality import GraspQuality, evaluate_grasp
from studio.mechanism import FingerMechanism, MotorModel
from studio.optimise import AnnealResult, GraspPoolObjective, anneal, fit_pulley_ratio, tune_mechanism
from studio.planar import PlanarClosing, close_against_outline, ejection_verdict
from studio.session import Session
from studio.sim.trajectory import Trajectory
from studio.sim.trial import TRIALS, run_trial

__all__ = [
    # the design
    "FIELD_SPECS", "MECHANISMS", "GripperDesign", "load_design", "derive",
    # printable parts and exports
    "FORMATS", "PART_NAMES", "build_parts", "export_3mf_plates", "export_all", "export_stl_bytes",
    "export_zip_bytes",
    # objects
    "get_object", "import_mesh", "list_objects", "object_names",
    # mechanism and closing
    "FingerMechanism", "MotorModel", "PlanarClosing", "close_against_outline", "ejection_verdict",
    # grasps
    "Grasp", "GraspPool", "GraspQuality", "build_pool", "evaluate_grasp", "plan_grasps",
    # simulation
    "TRIALS", "Trajectory", "run_trial",
    # sweeps and optimisation
    "AnnealResult", "GraspPoolObjective", "Sweep", "SweepResult", "anneal", "fit_pulley_ratio",
    "load_sweep", "make_runner", "parse_sweep", "run_sweep", "tune_mechanism",
    # the headless session behind the browser app
    "Session",
    # errors
    "DesignError", "GeometryError", "GraspError", "JobCancelledError", "ObjectError", "SimulationError",
    "StudioError",
]
