"""pybullet physics trials of a gripper design on household objects (SI units, world z up)."""
