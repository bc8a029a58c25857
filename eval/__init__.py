"""Evaluation, by role: ``benchmark`` (the drivers and the policy registry), ``metrics`` (tables, comparisons, failure
causes, keypoint metrics), ``studies`` (built on the benchmark), ``speed`` (speed and memory benchmarks) and ``plots``.
``run_benchmark.py`` is the manipulation benchmark's command."""
