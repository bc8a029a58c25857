"""Evaluation: the manipulation and perception benchmarks, their tables, plots and speed benchmarks."""
