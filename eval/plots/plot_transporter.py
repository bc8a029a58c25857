"""Figure of what the Transporter learned: keypoints on source/target pairs and the decoded target occupancy.

For a few evaluation pairs (unseen categories by default) it draws the source and target clouds with corresponding
keypoints in the same colours, and the target reconstructed by the implicit decoder from the *transported* volume
(source features moved by the keypoint heatmaps, Eq. 3): the queries of a dense grid whose occupancy exceeds 0.5.

    articulated-goal-plot-transporter --data data/perception/test_unseen --out docs/transporter_keypoints.png
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from articulated_goal.common.cli import command_parser
from articulated_goal.envs.frames import KEYPOINT_COLOURS
from articulated_goal.transporter.detector import TransporterDetector
from articulated_goal.transporter.keypoints import gaussian_heatmaps, transport
from articulated_goal.transporter.normalize import keypoints_to_world, resample_indices, shared_frame, to_normalized
from articulated_goal.transporter.sequences import list_sequences, load_sequence

if TYPE_CHECKING:
    from matplotlib.figure import Figure

logger = logging.getLogger(__name__)

GRID_QUERIES = 48  # per axis of the decoded occupancy grid in the normalized cube [-0.5, 0.5]³


@torch.inference_mode()
def decode_pair(detector: TransporterDetector, src: np.ndarray, tgt: np.ndarray, seed: int = 0) -> dict:
    """Keypoints of both clouds and the target's occupancy decoded from transported source features (world)."""
    model, cfg = detector.model, detector.model.cfg
    rng = np.random.default_rng(seed)
    picked = [pc[resample_indices(len(pc), detector.num_points, rng)] for pc in (src, tgt)]
    center, scale = shared_frame(picked)
    p, q = (torch.from_numpy(to_normalized(pc, center, scale)).unsqueeze(0) for pc in picked)
    kp_src, kp_tgt = model.keypoints(p, q)
    moved = transport(
        gaussian_heatmaps(kp_src, cfg.grid, cfg.sigma),
        gaussian_heatmaps(kp_tgt, cfg.grid, cfg.sigma),
        model.geometry(p),
        model.geometry(q),
    )
    axis = (np.arange(GRID_QUERIES) + 0.5) / GRID_QUERIES - 0.5
    queries = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
    occupancy = torch.sigmoid(model.decoder(torch.from_numpy(queries).unsqueeze(0), moved))[0].numpy()
    return {
        "kp_src": keypoints_to_world(kp_src[0].numpy(), center, scale),
        "kp_tgt": keypoints_to_world(kp_tgt[0].numpy(), center, scale),
        "occupied": queries[occupancy > 0.5] * scale + center,
    }


def build_parser() -> argparse.ArgumentParser:
    parser = command_parser(__doc__, "articulated-goal-plot-transporter")
    parser.add_argument("--checkpoint", default=None, help="Transporter checkpoint (default: the shipped one)")
    parser.add_argument("--data", default="data/perception/test_unseen", help="sequence folder to draw pairs from")
    parser.add_argument(
        "--categories",
        default="Door,Oven,Dishwasher,Table",
        help="comma-separated categories, one pair each (default: %(default)s)",
    )
    parser.add_argument("--out", default="results/transporter_keypoints.png", help="output PNG (default: %(default)s)")
    return parser


def _draw_cloud(ax: Any, cloud: np.ndarray, kps: np.ndarray | None, everything: np.ndarray) -> None:
    """At most 3,000 points of a cloud, its keypoints (if any) in their colours, in a cube around the whole pair;
    ``ax`` a 3-D axes (mpl_toolkits.mplot3d has no type information)."""
    shown = cloud[np.random.default_rng(0).permutation(len(cloud))[:3000]]
    ax.scatter(*shown.T, s=0.6, c="0.55" if kps is not None else "tab:cyan", depthshade=False)
    if kps is not None:
        ax.scatter(
            *kps.T,
            s=55,
            depthshade=False,
            edgecolors="k",
            c=[np.array(KEYPOINT_COLOURS[i % len(KEYPOINT_COLOURS)]) / 255 for i in range(len(kps))],
        )
    centre, half = (
        (everything.max(0) + everything.min(0)) / 2,
        (everything.max(0) - everything.min(0)).max() / 2,
    )
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.view_init(elev=25, azim=-70)
    ax.set_axis_off()


def _draw_pair(fig: Figure, row: int, rows: int, cat: str, seq: dict, detector: TransporterDetector) -> None:
    """Row ``row`` of the figure: a pair of ``seq`` with its keypoints, and the target decoded from the source."""
    a, b = 1, len(seq["points"]) - 2  # two well separated states of the sweep
    src, tgt = seq["points"][a], seq["points"][b]
    out = decode_pair(detector, src, tgt)
    panels = (
        ("source", src, out["kp_src"]),
        ("target", tgt, out["kp_tgt"]),
        ("target decoded from transported features", out["occupied"], None),
    )
    everything = np.concatenate([src, tgt])
    for col, (title, cloud, kps) in enumerate(panels):
        ax = fig.add_subplot(rows, 3, 3 * row + col + 1, projection="3d")
        _draw_cloud(ax, cloud, kps, everything)
        ax.set_title(f"{cat} #{seq['instance']}: {title}" if col == 0 else title, fontsize=9)


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    categories = args.categories.split(",")
    try:
        sequences = {cat: list_sequences(args.data, [cat]) for cat in categories}
    except FileNotFoundError as exc:  # the default folder before articulated-goal-make-dataset made it
        parser.error(f"--data: {exc} (make it with articulated-goal-make-dataset)")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    detector = (
        TransporterDetector.from_checkpoint(args.checkpoint)
        if args.checkpoint
        else TransporterDetector.from_checkpoint()
    )
    fig = plt.figure(figsize=(10.5, 3.2 * len(categories)))
    for row, cat in enumerate(categories):
        paths = sequences[cat]
        if not paths:
            raise SystemExit(f"{args.data}: no sequences of {cat}")
        _draw_pair(fig, row, len(categories), cat, load_sequence(paths[0]), detector)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=90)
    logger.info(f"wrote {args.out}")


if __name__ == "__main__":
    main()
