"""The bounds on every size the suite reads from a file, stated once (docs/robustness.md, "Limits").

A checkpoint, an asset or a run-folder record comes from elsewhere; a size inside it (an archive member's length, a
point count, a grid, a mesh's bytes) would otherwise reach the allocator as it is. Each is checked against its bound
here before anything of that size is allocated, and a value past it is a ``ValueError`` (a ``CheckpointError`` for
checkpoints) naming the file, the key and the bound. Each bound leaves room to spare above what the suite ships or
reads (the margin is given beside it), so that only a damaged or hostile file meets one.
"""

from __future__ import annotations

import math

MiB = 2**20

# Checkpoints (zip archives: an SB3 .zip, a torch .pt and the policy.pth inside an SB3 .zip), checked from the zip
# central directory before any member is inflated. Shipped (articulated_goal_data/checkpoints): largest member
# 0.88 MiB (sb3_ppo.zip's policy.optimizer.pth), largest total 2.35 MiB (transporter_cpu.pt). The paper-size
# Transporter (8,969,970 parameters) saved with its Adam state is about 103 MiB, its largest tensor 5.1 MiB.
MAX_CHECKPOINT_MEMBER_BYTES = 64 * MiB  # 72x the largest shipped member, 12x the paper model's largest tensor
MAX_CHECKPOINT_TOTAL_BYTES = 512 * MiB  # 218x the largest shipped checkpoint, 5x the paper model with its Adam state

# Sizes in a checkpoint's config or metadata, checked before a model or an observation space is built.
MAX_POINTS = 2**16  # points per cloud or queries per sample: 13x the paper's 5,000 (shipped: 512 and 1,024)
MAX_KEYPOINTS = 256  # keypoints per object: the paper's m = 6 (its ablation goes to 10)
MAX_GRID = 128  # cells per side of the Transporter's volume: 2x the paper's 64 (shipped: 16)
MAX_WIDTH = 4096  # channels of any layer: 6x the paper model's widest tensor dimension (640), shipped 320
MAX_DEPTH = 32  # blocks or levels of a network: 6x the paper's deepest stack (5 blocks)

# Assets. The real objects in /work/shared/partnet_mobility (59 instances, 2,916 OBJ files): largest mesh 0.43 MiB and
# 9,400 faces, largest URDF 64 KiB, .mtl 3 KiB and JSON file 7 KiB; revolute limits within [-3.11, 4.42] rad, prismatic
# within [-0.264, 1.0] units, joint origins within 0.82 units of their parent; object_meta_info.json scales 0.55
# (UMPNet), the procedural assets 1.0.
MAX_ASSET_FILE_BYTES = 64 * MiB  # any file of an instance (URDF, mesh, .mtl, JSON), from its size before it is read:
# 148x the largest real mesh
MAX_MESH_FACES = 1_000_000  # 106x the most faces of a real mesh
MAX_REVOLUTE_LIMIT = 4 * math.pi  # rad, |lower| and |upper|: 2.8x the widest real limit (two full turns each way)
MAX_PRISMATIC_LIMIT = 10.0  # URDF units (PartNet-Mobility objects are normalized to about two): 10x the widest
MAX_ORIGIN = 100.0  # URDF units, |x|, |y|, |z| of a joint or link origin: 120x the farthest real one
SCALE_RANGE = (0.01, 100.0)  # an object's scale (object_meta_info.json): around UMPNet's 0.55 and the bundled 1.0


def check_count(value, bound: int, where: str, low: int = 1) -> int:
    """``value`` as an int if it is one in ``[low, bound]``; ``ValueError`` naming ``where`` and the bound
    otherwise (a float, a bool, a string, or a size past the bound)."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= bound:
        raise ValueError(f"{where} must be an integer in [{low}, {bound}], got {value!r}")
    return value
