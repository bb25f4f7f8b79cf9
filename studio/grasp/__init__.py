"""Object-slicing grasp planner, grasp pool and wrench-space grasp quality (mm, object frame)."""
