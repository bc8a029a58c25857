"""A Where2Act-style per-point affordance model with a goal-conditioned critic."""
