"""Studies built on the benchmark: keypoint noise, camera resolution and observation point source."""
