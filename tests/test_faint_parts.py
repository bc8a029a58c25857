"""keypoint+ on parts of a few points: a knob's pointer fin or a key on a front face, which no distance finds enough
of for a small part's floor (docs/results.md, "Small parts in keypoint+"). The objects are a development probe built
here, in no category of the suite."""

from __future__ import annotations

import json

import numpy as np
import pytest
from articulated_goal.envs.assets.urdf_writer import ArticulationSpec
from articulated_goal.eval.benchmark import run_benchmark


def front_controls(root, n: int = 6, seed: int = 0) -> None:
    """``n`` boxes, each with one control on its front face (y = -d/2): even ones a knob with a pointer fin 2 cm
    proud, turning about its own axis 0..3-4.5 rad; odd ones a key pressed 1.8-2.5 cm into the face. Written as a
    user tree under a ``val_novel`` category's name."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        spec = ArticulationSpec("Printer")
        w, d, h = rng.uniform(0.35, 0.5), rng.uniform(0.25, 0.35), rng.uniform(0.25, 0.35)
        spec.add_box("base", (w, d, h), (0, 0, h / 2))
        front = -d / 2
        rk, kt = rng.uniform(0.03, 0.042), rng.uniform(0.025, 0.035)
        x, z = rng.uniform(-0.3, 0.3) * w, h * rng.uniform(0.4, 0.6)
        if i % 2 == 0:
            spec.add_link(
                "link_0",
                "base",
                "revolute",
                (x, front, z),
                axis=(0, -1, 0),
                limits=(0.0, rng.uniform(3.0, 4.5)),
                semantic="knob",
            )
            spec.add_cylinder("link_0", rk, kt, (x, front - kt / 2, z), axis="y", role="handle", sections=24)
            spec.add_box("link_0", (0.012, 0.02, rk * 0.95), (x, front - kt - 0.01, z + rk * 0.475))
        else:
            bw, bh, bt = rng.uniform(0.03, 0.04), rng.uniform(0.025, 0.03), rng.uniform(0.018, 0.025)
            spec.add_link(
                "link_0",
                "base",
                "prismatic",
                (x, front - bt - 0.008, z),
                axis=(0, 1, 0),
                limits=(0.0, bt),
                semantic="button",
            )
            spec.add_box("link_0", (bw, bt + 0.01, bh), (x, front - (bt + 0.008) / 2 + 0.001, z), role="handle")
        spec.write(root / "Printer" / f"probe{i}", {"source": "procedural", "instance": f"probe{i}"})


@pytest.mark.slow
def test_keypoint_plus_holds_and_moves_faint_parts(tmp_path):
    front_controls(tmp_path / "assets")
    out = tmp_path / "out"
    run_benchmark.run_benchmark(
        "keypoint+", split="val_novel", asset_root=str(tmp_path / "assets"), episodes_per_category=4, out=out
    )
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(records) == 4
    assert all(any(step["on_target"] for step in r["per_step"]) for r in records)  # held (before: 2 never were)
    assert sum(r["success"] for r in records) >= 3  # (before: none)
