"""Agrawal et al.'s inverse model on point clouds: (current, goal) -> suction point and drag."""
