"""Gripper Studio: design, simulate and export a tendon-driven movable-pulley adaptive gripper."""

__version__ = "0.1.0"
