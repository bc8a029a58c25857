"""What the benchmarks compute from their records: success tables, comparisons, failure causes and keypoint metrics."""
