"""Speed and memory of the 3D Implicit Transporter presets: inference per pair and training samples per second.

Each measurement runs in a fresh process, so its peak memory (resident set on the CPU, allocated memory on CUDA) is
its own. Inference is ``TransporterDetector.detect`` on two 4096-point world clouds (the perception data's size),
including resampling and normalization, with the detector's default test-time yaw views and, with ``--yaw-views``,
those views too. Training is full optimizer steps (forward, loss, backward, Adam) on
synthetic batches of the preset's sizes. Besides wall time, each step's process CPU time is recorded: on a shared
machine, CPU seconds per sample at one thread measure the work itself, where wall time also measures the neighbours.

``--code DIR ...`` measures other checkouts of the project with this same script (e.g. a ``git worktree`` of an
older commit), interleaved over ``--rounds`` so that all of them see the same machine; code from before
mixed precision (``common.precision``, before that ``transporter.precision``) trains in fp32.

    articulated-goal-bench-transporter                        # both presets
    articulated-goal-bench-transporter --preset cpu --threads 1 --steps 10
    articulated-goal-bench-transporter --preset cpu --threads 1 --profile 15   # + the top of the step's profile
    git worktree add /tmp/old <commit> && articulated-goal-bench-transporter --preset cpu --code /tmp/old . --rounds 3
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import multiprocessing as mp
import os
import resource
import time
from collections.abc import Callable
from contextlib import nullcontext
from pathlib import Path

import numpy as np
from articulated_goal.common.cli import CommandParser, command_parser, count, old_spelling, positive_int
from articulated_goal.common.progress import progress
from articulated_goal.eval.speed.checkouts import THIS_CHECKOUT, commit_of, run_in_checkout
from articulated_goal.transporter.views import parse_yaw_views

logger = logging.getLogger(__name__)

PAIR_POINTS = 4096  # points per cloud in the perception sequences (transporter.make_dataset)
PAPER_CPU_BATCH = 1  # the paper preset needs ≈ 6.4 GB of activations per training sample (docs/paper_notes.md §6.1)


def _peak_memory_mb(device: str) -> float:
    import torch

    if device == "cuda":
        return torch.cuda.max_memory_allocated() / 2**20
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux


def bench_inference(
    preset: str, threads: int, device: str, pairs: int, yaw_views: tuple[float, ...] | None = None
) -> dict:
    import torch
    from articulated_goal.transporter import detector as detectors
    from articulated_goal.transporter.config import get_preset
    from articulated_goal.transporter.model import Transporter

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    cfg = get_preset(preset)
    detector_class = getattr(detectors, "TransporterDetector", None)
    if detector_class is None:  # a checkout from before TransporterDetector named it KeypointDetector
        detector_class = detectors.KeypointDetector  # type: ignore[attr-defined]
    detector = detector_class(Transporter(cfg.model), cfg, device=device)
    rng = np.random.default_rng(0)
    pc_a = rng.uniform(-0.5, 0.5, (PAIR_POINTS, 3)) * [1.0, 0.6, 0.9]
    pc_b = pc_a + [0.05, 0.0, 0.0]

    def seconds_per_pair() -> list[float]:
        detector.detect(pc_a, pc_b)  # warm-up (allocations, kernels)
        times = []
        for _ in range(pairs):
            t = time.perf_counter()
            detector.detect(pc_a, pc_b)
            if device == "cuda":
                torch.cuda.synchronize()
            times.append(time.perf_counter() - t)
        return times

    times = seconds_per_pair()
    result = {
        "preset": preset,
        "mode": "inference",
        "s_per_pair_median": float(np.median(times)),
        "s_per_pair_min": float(np.min(times)),
        "pairs": pairs,
        "peak_mb": _peak_memory_mb(device),
    }
    if yaw_views and hasattr(detector, "yaw_views"):  # older code has one view only
        detector.yaw_views = yaw_views
        result.update(yaw_views=list(yaw_views), s_per_pair_views_median=float(np.median(seconds_per_pair())))
    return result


def _precision_tools(device: str, precision: str) -> tuple[Callable, Callable, str]:
    """(autocast_context, optimizer_step, ``precision`` resolved) of the checkout this runs in: common.precision's,
    transporter.precision's in a checkout from before common.training, fp32 in one from before mixed precision on
    the CPU."""
    import articulated_goal.transporter as transporter
    import torch

    code = Path(transporter.__file__).parents[1]
    for folder in ("common", "transporter"):
        if (code / folder / "precision.py").exists():
            tools = importlib.import_module(f"articulated_goal.{folder}.precision")
            return (
                tools.autocast_context,
                tools.optimizer_step,
                tools.resolve_precision(torch.device(device), precision),
            )
    return _fp32_autocast_context, _fp32_optimizer_step, "fp32"


def _fp32_autocast_context(device, precision) -> tuple:
    """No autocast and no gradient scaler: a checkout from before mixed precision."""
    return nullcontext(), None


def _fp32_optimizer_step(loss, optimizer, scaler) -> None:
    """A plain backward pass and Adam step: a checkout from before mixed precision."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()


def bench_training(
    preset: str, threads: int, device: str, steps: int, batch: int | None, precision: str, profile: int = 0
) -> dict:
    import torch
    from articulated_goal.transporter.config import get_preset
    from articulated_goal.transporter.losses import transporter_loss
    from articulated_goal.transporter.model import Transporter

    autocast_context, optimizer_step, precision = _precision_tools(device, precision)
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
    amp, scaler = autocast_context(dev, precision)

    def step() -> None:
        with amp:
            out = model(*clouds, queries)
        loss, _ = transporter_loss(out, labels, cfg.train)
        optimizer_step(loss, opt, scaler)
        if device == "cuda":
            torch.cuda.synchronize()

    step()  # warm-up
    times, cpu_times = [], []
    for _ in range(steps):
        t, c = time.perf_counter(), time.process_time()
        step()
        times.append(time.perf_counter() - t)
        cpu_times.append(time.process_time() - c)
    per_step = float(np.median(times))
    cpu_per_step = float(np.median(cpu_times))
    result = {
        "preset": preset,
        "mode": "training",
        "batch": b,
        "precision": precision,
        "s_per_step_median": per_step,
        "samples_per_s": b / per_step,
        "cpu_s_per_step_median": cpu_per_step,
        "samples_per_cpu_s": b / cpu_per_step,
        "steps": steps,
        "peak_mb": _peak_memory_mb(device),
    }
    if profile:
        result["profile"] = profile_training_step(step, device, profile)
    return result


def profile_training_step(step, device: str, rows: int) -> str:
    """torch.profiler's table of the ``rows`` operators with the most self time over two training steps."""
    from torch.profiler import ProfilerActivity, profile

    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if device == "cuda" else [])
    with profile(activities=activities) as prof:
        for _ in range(2):
            step()
    key = "self_cuda_time_total" if device == "cuda" else "self_cpu_time_total"
    return prof.key_averages().table(sort_by=key, row_limit=rows)


def _run(job: tuple) -> dict:
    kind, *args = job
    return bench_inference(*args) if kind == "inference" else bench_training(*args)


def _add_inference_arguments(p: CommandParser) -> None:
    """What is timed: presets, threads and device, and the inference pairs (with optional test-time views)."""
    p.add_argument(
        "--preset", dest="presets", default="cpu,paper", help="comma-separated presets (default: %(default)s)"
    )
    old_spelling(p, "--preset", "--presets")
    p.add_argument("--threads", type=positive_int, default=2, help="torch CPU threads (default: %(default)s)")
    p.add_argument("--device", default=None, help="cpu or cuda (default: cuda if available)")
    p.add_argument(
        "--yaw-views",
        type=parse_yaw_views,
        metavar="DEG[,DEG...]",
        help="also time inference with these test-time views (transporter.views), e.g. --yaw-views=-45,0,45",
    )
    p.add_argument(
        "--pairs-per-preset",
        dest="pairs",
        metavar="N",
        type=positive_int,
        default=10,
        help="timed inference pairs per preset (default: %(default)s)",
    )
    old_spelling(p, "--pairs-per-preset", "--pairs")


def _add_training_arguments(p: CommandParser) -> None:
    """The timed training steps: how many, their batch and their autocast precision."""
    from articulated_goal.common.precision import PRECISIONS

    p.add_argument(
        "--steps",
        dest="train_steps",
        metavar="N",
        type=positive_int,
        default=5,
        help="timed training steps (default: %(default)s; the paper preset on a CPU always takes 1)",
    )
    old_spelling(p, "--steps", "--train-steps")
    p.add_argument(
        "--batch-size",
        dest="batch",
        metavar="N",
        type=positive_int,
        help="training batch (default: the preset's; paper on CPU: 1)",
    )
    old_spelling(p, "--batch-size", "--batch")
    p.add_argument(
        "--precision",
        default="auto",
        choices=PRECISIONS,
        help="training autocast, as transporter.train's --precision (default: %(default)s)",
    )


def build_parser() -> argparse.ArgumentParser:
    p = command_parser(__doc__, "articulated-goal-bench-transporter")
    _add_inference_arguments(p)
    _add_training_arguments(p)
    p.add_argument(
        "--code", nargs="+", default=[THIS_CHECKOUT], help="checkouts of the project to measure (default: this one)"
    )
    p.add_argument(
        "--rounds", type=positive_int, default=1, help="interleaved repetitions per checkout (default: %(default)s)"
    )
    p.add_argument(
        "--profile",
        type=count(low=0),
        default=0,
        metavar="N",
        help="also print torch.profiler's top N operators of two training steps (default: off)",
    )
    p.add_argument("--out", default="results/bench_transporter.json", help="where to write the figures as JSON")
    return p


def _jobs(args: argparse.Namespace, device: str, presets: list[str]) -> list[tuple]:
    """Each preset's inference and training measurement (the paper preset on a CPU: fewer pairs, one step)."""
    jobs: list[tuple] = []
    for preset in presets:
        slow = preset == "paper" and device == "cpu"
        jobs.append(
            ("inference", preset, args.threads, device, min(args.pairs, 3) if slow else args.pairs, args.yaw_views)
        )
        jobs.append(
            (
                "training",
                preset,
                args.threads,
                device,
                1 if slow else args.train_steps,
                args.batch,
                args.precision,
                args.profile,
            )
        )
    return jobs


def _print_table(results: list[dict], args: argparse.Namespace, presets: list[str], where: str) -> None:
    """The medians over the rounds per checkout and preset, then the training profiles (round 0)."""
    logger.info(f"\n3D Implicit Transporter on {where}; medians over {args.rounds} round(s)")
    logger.info(
        "| code | preset | inference s/pair | with --yaw-views | peak MB | train batch | precision | s/step | "
        "samples/s | samples per CPU-s | peak MB |"
    )
    logger.info("|---|---|---|---|---|---|---|---|---|---|---|")
    for code in args.code:
        for preset in presets:
            inf = [r for r in results if (r["code"], r["preset"], r["mode"]) == (code, preset, "inference")]
            tr = [r for r in results if (r["code"], r["preset"], r["mode"]) == (code, preset, "training")]
            med = lambda rows, key: float(np.median([row[key] for row in rows]))  # noqa: E731
            timed = [row["s_per_pair_views_median"] for row in inf if "s_per_pair_views_median" in row]
            views = f"{np.median(timed):.3f}" if timed else "—"
            logger.info(
                f"| {tr[0]['commit']} | {preset} | {med(inf, 's_per_pair_median'):.3f} | {views} | "
                f"{med(inf, 'peak_mb'):.0f} | "
                f"{tr[0]['batch']} | {tr[0]['precision']} | {med(tr, 's_per_step_median'):.2f} | "
                f"{med(tr, 'samples_per_s'):.2f} | {med(tr, 'samples_per_cpu_s'):.2f} | "
                f"{med(tr, 'peak_mb'):.0f} |"
            )
    for r in results:
        if r.get("profile") and r["round"] == 0:
            logger.info(f"\nprofile of two training steps, {r['commit']} {r['preset']}:\n{r['profile']}")


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    import torch

    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    presets = args.presets.split(",")
    results = []
    ctx = mp.get_context("spawn")
    runs = [(r, code, job) for r in range(args.rounds) for job in _jobs(args, device, presets) for code in args.code]
    for r, code, job in progress(runs, desc="bench_transporter", unit="job"):
        row = run_in_checkout(ctx, code, _run, (job,))  # a fresh process: its own peak memory
        results.append({**row, "code": code, "commit": commit_of(code), "round": r})
    where = (
        f"{torch.cuda.get_device_name()}"
        if device == "cuda"
        else f"{args.threads} thread(s), {os.cpu_count()} CPU cores, load {os.getloadavg()[0]:.1f}"
    )
    _print_table(results, args, presets, where)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"device": device, "where": where, "results": results}, indent=1))
    logger.info(f"wrote {out}")


if __name__ == "__main__":
    main()
