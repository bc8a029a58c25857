"""The benchmark drivers: the policy registry, the manipulation, perception and articulation benchmarks, and both on
real objects."""
