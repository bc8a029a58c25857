"""Policies for ``ArticulatedGoal-v0``: the Policy and KeypointDetector protocols, the oracle, the keypoint policy."""
