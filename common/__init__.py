"""Machinery shared by every package of the suite and below all of them: resumable jobs, geometry, and the
training loop with its checkpoints, mixed precision and process group."""
