"""Studies that test a claim of the paper with many trials: `fig13`, the fair test of its Fig. 13
(a movable pulley holds light objects that closing the links one by one ejects)."""

from studio.study.config import NETWORKS, StudyConfig, StudyError, equal_torque_factor, network_design
from studio.study.run import StudyResult, load_study, representative_trial, run_study
from studio.study.stats import wilson_interval
from studio.study.tasks import Task, run_task

__all__ = ["NETWORKS", "StudyConfig", "StudyError", "StudyResult", "Task", "equal_torque_factor", "load_study",
           "network_design", "representative_trial", "run_study", "run_task", "wilson_interval"]
