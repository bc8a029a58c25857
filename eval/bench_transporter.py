"""Speed and memory of the 3D Implicit Transporter presets: inference per pair and training samples per second.

Each measurement runs in a fresh process, so its peak memory (resident set on the CPU, allocated memory on CUDA) is
its own. Inference is ``KeypointDetector.detect`` on two 4096-point world clouds (the perception data's size),
including resampling and normalization. Training is full optimizer steps (forward, loss, backward, Adam) on
synthetic batches of the preset's sizes. The ``cpu`` preset's target on 2 CPU cores: ≤ 0.2 s per pair.

    python eval/bench_transporter.py                        # both presets
    python eval/bench_transporter.py --presets cpu --threads 1 --train-steps 10
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run as a script from a checkout

PAIR_POINTS = 4096  # points per cloud in the perception sequences (transporter.make_dataset)
PAPER_CPU_BATCH = 1  # the paper preset needs ≈ 6.4 GB of activations per training sample (docs/paper_notes.md §6.1)


def _peak_memory_mb(device: str) -> float:
    import torch
    if device == "cuda":
        return torch.cuda.max_memory_allocated() / 2 ** 20
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux


def bench_inference(preset: str, threads: int, device: str, pairs: int) -> dict:
    import torch
    from transporter.config import get_preset
    from transporter.detector import TransporterDetector as KeypointDetector
    from transporter.model import Transporter
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg = get_preset(preset)
    detector = KeypointDetector(Transporter(cfg.model), cfg, device=device)
    rng = np.random.default_rng(0)
    pc_a = rng.uniform(-0.5, 0.5, (PAIR_POINTS, 3)) * [1.0, 0.6, 0.9]
    pc_b = pc_a + [0.05, 0.0, 0.0]
    detector.detect(pc_a, pc_b)  # warm-up (allocations, kernels)
    times = []
    for _ in range(pairs):
        t = time.perf_counter()
        detector.detect(pc_a, pc_b)
        if device == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t)
    return {"preset": preset, "mode": "inference", "s_per_pair_median": float(np.median(times)),
            "s_per_pair_min": float(np.min(times)), "pairs": pairs, "peak_mb": _peak_memory_mb(device)}


def bench_training(preset: str, threads: int, device: str, steps: int, batch: int | None) -> dict:
    import torch
    from transporter.config import get_preset
    from transporter.losses import transporter_loss
    from transporter.model import Transporter
    from transporter.train import autocast_context, optimizer_step
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg = get_preset(preset)
    b = batch or (PAPER_CPU_BATCH if preset == "paper" and device == "cpu" else cfg.train.batch_size)
    dev = torch.device(device)
    model = Transporter(cfg.model).to(dev).train()
    opt = torch.optim.Adam(model.parameters(), lr=cfg.train.lr)
    n, q = cfg.data.num_points, cfg.data.on_queries + cfg.data.off_queries
    clouds = [torch.rand(b, n, 3, device=dev) - 0.5 for _ in range(3)]
    queries = torch.rand(b, q, 3, device=dev) - 0.5
    labels = (torch.arange(q, device=dev) < cfg.data.on_queries).float().expand(b, q)
    amp, scaler = autocast_context(dev)

    def step() -> None:
        with amp:
            out = model(*clouds, queries)
        loss, _ = transporter_loss(out, labels, cfg.train)
        optimizer_step(loss, opt, scaler)
        if device == "cuda":
            torch.cuda.synchronize()

    step()  # warm-up
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        step()
        times.append(time.perf_counter() - t)
    per_step = float(np.median(times))
    return {"preset": preset, "mode": "training", "batch": b, "s_per_step_median": per_step,
            "samples_per_s": b / per_step, "steps": steps, "peak_mb": _peak_memory_mb(device)}


def _run(job: tuple) -> dict:
    kind, *args = job
    return bench_inference(*args) if kind == "inference" else bench_training(*args)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--presets", default="cpu,paper", help="comma-separated presets (default: %(default)s)")
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (default: %(default)s)")
    p.add_argument("--device", default=None, help="cpu or cuda (default: cuda if available)")
    p.add_argument("--pairs", type=int, default=10, help="timed inference pairs per preset (default: %(default)s)")
    p.add_argument("--train-steps", type=int, default=5, help="timed training steps (default: %(default)s; "
                                                               "the paper preset on a CPU always takes 1)")
    p.add_argument("--batch", type=int, help="training batch (default: the preset's; paper on CPU: 1)")
    p.add_argument("--out", default="results/bench_transporter.json", help="where to write the figures as JSON")
    args = p.parse_args(argv)
    import torch
    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    presets = args.presets.split(",")
    jobs = []
    for preset in presets:
        slow = preset == "paper" and device == "cpu"
        jobs.append(("inference", preset, args.threads, device, min(args.pairs, 3) if slow else args.pairs))
        jobs.append(("training", preset, args.threads, device, 1 if slow else args.train_steps, args.batch))
    results = []
    ctx = mp.get_context("spawn")
    for job in tqdm(jobs, desc="bench_transporter", unit="job"):
        with ctx.Pool(1) as pool:  # a fresh process per figure: its own peak memory
            results.append(pool.apply(_run, (job,)))
    where = f"{torch.cuda.get_device_name()}" if device == "cuda" else f"{args.threads} thread(s), " \
            f"{os.cpu_count()} CPU cores, load {os.getloadavg()[0]:.1f}"
    print(f"\n3D Implicit Transporter on {where}")
    print("| preset | inference s/pair (median) | peak MB | train batch | s/step | samples/s | peak MB |")
    print("|---|---|---|---|---|---|---|")
    for preset in presets:
        inf = next(r for r in results if r["preset"] == preset and r["mode"] == "inference")
        tr = next(r for r in results if r["preset"] == preset and r["mode"] == "training")
        print(f"| {preset} | {inf['s_per_pair_median']:.3f} | {inf['peak_mb']:.0f} | {tr['batch']} | "
              f"{tr['s_per_step_median']:.2f} | {tr['samples_per_s']:.2f} | {tr['peak_mb']:.0f} |")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"device": device, "where": where, "results": results}, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
