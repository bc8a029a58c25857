"""Policies for ``ArticulatedGoal-v0``: the Policy protocol, the privileged oracle and the keypoint policy."""
