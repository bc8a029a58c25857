"""Data shipped inside the package: the trained checkpoints in ``checkpoints/`` (package data, so an installed copy
carries them; ``common.resources`` finds them). No code lives here."""
