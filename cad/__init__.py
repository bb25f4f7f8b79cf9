"""Parametric CAD of the gripper's printed parts (manifold3d only, millimetres)."""
