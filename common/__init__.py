"""Machinery shared by every package of the suite and below all of them: resumable jobs and geometry."""
