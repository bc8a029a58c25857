"""A stable-baselines3 agent on ``ArticulatedGoal-v0``: action adapter, PointNet extractor, training, policy."""
