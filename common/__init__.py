"""Machinery shared by every package of the suite, below all of them: resumable jobs."""
