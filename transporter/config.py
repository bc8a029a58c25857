"""Presets of the 3D Implicit Transporter: network sizes, data sampling and training settings in one record.

``paper`` is the authors' layout (docs/paper_notes.md §1, §6.1, §7; paper supplement Tab. "hyper-parameters"); its
parameter count is the released model's 8,965,991. ``cpu`` is a smaller grid and narrower layers that train to
useful keypoints on two CPU cores (the paper's "volume size" ablation shows 16³ and 32³ grids work). ``tiny`` only
exists for fast tests. A config is stored inside every checkpoint (``to_dict``) and rebuilt from it (``from_dict``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, is_dataclass, replace
from typing import Any, get_origin, get_type_hints

from articulated_goal.common.limits import MAX_DEPTH, MAX_GRID, MAX_KEYPOINTS, MAX_POINTS, MAX_WIDTH, check_count


@dataclass(frozen=True)
class SetAbstractionConfig:
    """One PointNet++ set-abstraction level: FPS centres, ball radius (normalized object units), neighbours, MLP."""

    centres: int
    radius: float
    neighbours: int
    mlp: tuple[int, ...]


@dataclass(frozen=True)
class ModelConfig:
    grid: int = 64  # C_h = C_w = C_d (supplement Tab. hyper-parameters)
    feat_dim: int = 32  # C_1/C_2/C_3/C_5/C_e: point and volume channels (docs/paper_notes.md §1.3)
    hidden_dim: int = 32  # ResnetBlockFC width of the local-pool PointNets and the decoder
    point_blocks: int = 5  # ResnetBlockFC blocks; blocks 1.. are preceded by local max pooling
    unet_f_maps: int = 32  # docs/paper_notes.md §1.4: f_maps 32, 4 levels -> [32, 64, 128, 256]
    unet_levels: int = 4
    unet_groups: int = 8  # GroupNorm groups (gcd with the channel count when it does not divide)
    sa1: SetAbstractionConfig = SetAbstractionConfig(512, 0.2, 32, (64, 64, 128))  # docs/paper_notes.md §1.5 A
    sa2: SetAbstractionConfig = SetAbstractionConfig(128, 0.4, 64, (128, 128, 256))  # N_2 = 128, C_4 = 256
    fp2: tuple[int, ...] = (512, 256)  # docs/paper_notes.md §1.5 C: FP2 on [SA1 features, SA2 + attention]
    fp1: tuple[int, ...] = (256, 128, 64)
    num_keypoints: int = 6  # m (paper Tab. keypoint ablation: m = 6 best)
    sigma: float = 0.15  # heatmap e^-1 radius in grid units [-1, 1] (docs/paper_notes.md §1.7, B9)
    decoder_blocks: int = 5


@dataclass(frozen=True)
class DataConfig:
    num_points: int = 5000  # N_1 input points per frame (docs/paper_notes.md §3.3)
    on_queries: int = 5000  # occupancy queries on the target surface, label 1
    off_queries: int = 5000  # uniform in the normalized cube, label 0
    gap_range: tuple[float, float] = (0.15, 0.45)  # frame-to-frame joint change in a triplet, fraction of range
    jitter_sigma: float = 0.005  # per-point Gaussian noise, m (docs/paper_notes.md §6.2 B2)
    jitter_clip: float = 0.01
    yaw_range: float = math.pi  # extra yaw U(±yaw_range) about world z; π = the authors' U[0°, 360°)


@dataclass(frozen=True)
class TrainConfig:
    batch_size: int = 8  # docs/paper_notes.md §6.1
    lr: float = 1e-4  # Adam (docs/paper_notes.md §6.1)
    weight_decay: float = 5e-4
    max_steps: int = 54_000  # 50 epochs x 1080 iterations (docs/paper_notes.md §6.1)
    lr_drop_at: float = 0.6  # x0.1 at epoch 30 of 50
    lr_drop: float = 0.1
    val_every: int = 500
    val_samples: int = 1230  # the authors' val size; a fixed, seeded subset of the val split
    seed: int = 41  # 42 + local_rank on one GPU (docs/paper_notes.md §6.1)
    occ_t_weight: float = 1.0  # docs/paper_notes.md §2: BCE_transp + BCE_ori + 0.01 (0.1 axis + corr)
    occ_s_weight: float = 1.0
    corr_weight: float = 0.01  # lambda_1
    axis_weight: float = 0.001  # lambda_2
    min_axis_angle: float = 0.05  # rad; below it (and near pi) the rotation axis is noise: no axis term


@dataclass(frozen=True)
class TransporterConfig:
    name: str = "paper"
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TransporterConfig:
        """Inverse of ``to_dict``; unknown or missing keys, and sizes past their bounds (:func:`check_sizes`), raise
        ``ValueError`` (an incompatible checkpoint)."""
        config = dataclass_from_dict(cls, d, "config")
        check_sizes(config)
        return config


def check_sizes(config: TransporterConfig) -> None:
    """``ValueError`` naming the key of a size past its bound (``common/limits.py``): a config read from a
    checkpoint is checked before a model of its sizes is built or a cloud of its point counts sampled."""
    m, d = config.model, config.data
    for key, bound in (
        ("grid", MAX_GRID),
        ("num_keypoints", MAX_KEYPOINTS),
        ("feat_dim", MAX_WIDTH),
        ("hidden_dim", MAX_WIDTH),
        ("unet_f_maps", MAX_WIDTH),
        ("unet_groups", MAX_WIDTH),
        ("point_blocks", MAX_DEPTH),
        ("unet_levels", MAX_DEPTH),
        ("decoder_blocks", MAX_DEPTH),
    ):
        check_count(getattr(m, key), bound, f"config 'model.{key}'")
    check_count(
        m.unet_f_maps * 2 ** (m.unet_levels - 1),
        MAX_WIDTH,
        "config 'model.unet_f_maps' x 2^(unet_levels - 1) (the UNet's widest level)",
    )
    for name in ("sa1", "sa2"):
        sa = getattr(m, name)
        check_count(sa.centres, MAX_POINTS, f"config 'model.{name}.centres'")
        check_count(sa.neighbours, MAX_POINTS, f"config 'model.{name}.neighbours'")
    for name, layers in (("sa1.mlp", m.sa1.mlp), ("sa2.mlp", m.sa2.mlp), ("fp2", m.fp2), ("fp1", m.fp1)):
        check_count(len(layers), MAX_DEPTH, f"config 'model.{name}' (its number of layers)")
        for width in layers:
            check_count(width, MAX_WIDTH, f"config 'model.{name}' (a layer's width)")
    for key in ("num_points", "on_queries", "off_queries"):
        check_count(getattr(d, key), MAX_POINTS, f"config 'data.{key}'")


def dataclass_from_dict(kind: type, d: Any, where: str) -> Any:
    """Rebuild a (nested) frozen dataclass from ``asdict`` output; ``where`` names the record in errors."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(d).__name__}")
    hints = get_type_hints(kind)
    names = {f.name for f in fields(kind)}
    unknown, missing = set(d) - names, names - set(d)
    if unknown or missing:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)}, missing keys {sorted(missing)}")
    values = {}
    for name in names:
        hint = hints[name]
        if isinstance(hint, type) and is_dataclass(hint):
            values[name] = dataclass_from_dict(hint, d[name], f"{where}.{name}")
        elif get_origin(hint) is tuple:
            values[name] = tuple(d[name])
        else:
            values[name] = d[name]
    return kind(**values)


# The cpu preset: a 16³ grid (paper Tab. "volume size": 16³ still gives RR 0.567 vs 0.611 at 64³), half-width point
# layers, a 3-level UNet (16³ -> 8³ -> 4³), N_1 = 1024 points, SA 128/64 centres, 1024 + 1024 queries. Measured on
# one busy core: ~6 training samples/s at batch 8 and ~0.03 s per detected pair. It trains ~2k steps (~40 min)
# instead of 54k, hence Adam at 1e-3 instead of 1e-4; the loss weights, m and σ are the paper's.
CPU_MODEL = ModelConfig(
    grid=16,
    feat_dim=16,
    hidden_dim=16,
    unet_f_maps=16,
    unet_levels=3,
    sa1=SetAbstractionConfig(128, 0.2, 16, (32, 32, 64)),
    sa2=SetAbstractionConfig(64, 0.4, 16, (64, 64, 128)),
    fp2=(128, 64),
    fp1=(64, 32),
)

CPU_PRESET = TransporterConfig(
    name="cpu",
    model=CPU_MODEL,
    data=DataConfig(num_points=1024, on_queries=1024, off_queries=1024),
    train=TrainConfig(batch_size=8, lr=1e-3, max_steps=2000, val_every=250, val_samples=160),
)

PRESETS: dict[str, TransporterConfig] = {
    "paper": TransporterConfig(),
    "cpu": CPU_PRESET,
    # The candidates of the equal-compute preset comparison (docs/results.md, Perception): the cpu
    # preset with the paper's next "volume size" up (32³), and with twice the channels; everything else the same.
    "cpu-32": replace(CPU_PRESET, name="cpu-32", model=replace(CPU_MODEL, grid=32)),
    "cpu-wide": replace(
        CPU_PRESET, name="cpu-wide", model=replace(CPU_MODEL, feat_dim=32, hidden_dim=32, unet_f_maps=32)
    ),
    "tiny": TransporterConfig(
        name="tiny",
        model=replace(
            CPU_MODEL,
            grid=8,
            feat_dim=8,
            hidden_dim=8,
            unet_f_maps=8,
            unet_levels=2,
            point_blocks=2,
            sa1=SetAbstractionConfig(32, 0.3, 8, (16, 16)),
            sa2=SetAbstractionConfig(16, 0.5, 8, (16, 32)),
            fp2=(32,),
            fp1=(16,),
            num_keypoints=4,
            decoder_blocks=2,
        ),
        data=DataConfig(num_points=128, on_queries=128, off_queries=128),
        train=TrainConfig(batch_size=2, lr=3e-3, max_steps=200, val_every=50, val_samples=4),
    ),
}


def get_preset(name: str) -> TransporterConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown config {name!r}; presets: {', '.join(PRESETS)}")
    return PRESETS[name]
