"""Baselines: keypoint detectors and learned manipulation policies to compare the keypoint policy against."""
