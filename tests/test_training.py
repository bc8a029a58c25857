"""common.training on its own, with a toy regression: exact resume after SIGTERM (also from the two trainers' older
``last.pt`` layouts), weights-only snapshots, the time limit, the learning-rate drop, and clear refusals."""

from __future__ import annotations

import os
import signal
from dataclasses import replace

import numpy as np
import pytest
import torch
from articulated_goal.common.checkpoint import read_model_checkpoint
from articulated_goal.common.distributed import Distributed
from articulated_goal.common.training import Schedule, TrainingJob, previous_run, train

FMT = "articulated-goal/toy"
SCHEDULE = Schedule(max_steps=6, lr=0.05, weight_decay=0.0, val_every=2, lr_drop=0.1, lr_drop_at=0.6, log_every=1)


def toy_batch(step: int) -> dict[str, torch.Tensor]:
    rng = np.random.default_rng([0, step])
    x = torch.from_numpy(rng.normal(size=(4, 3)).astype(np.float32))
    return {"x": x, "y": x @ torch.tensor([[1.0], [-2.0], [0.5]])}


def toy_loss(net: torch.nn.Module, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
    loss = torch.nn.functional.mse_loss(net(batch["x"]), batch["y"])
    return loss, {"loss": float(loss.detach())}


def toy_job(sigterm_at: int | None = None, loss=toy_loss) -> TrainingJob:
    """A linear model; with ``sigterm_at`` the process gets SIGTERM when the batch of that step is drawn."""

    def batches(start: int):
        step = start
        while True:
            if step == sigterm_at:
                os.kill(os.getpid(), signal.SIGTERM)
            yield toy_batch(step)
            step += 1

    torch.manual_seed(0)
    return TrainingJob(
        model=torch.nn.Linear(3, 1),
        fmt=FMT,
        config={"size": 3},
        batches=batches,
        val_batches=[toy_batch(10**6)],
        loss=loss,
        samples_per_step=4,
    )


def resume(out, job: TrainingJob, schedule: Schedule = SCHEDULE):
    payload = previous_run(out, True, lambda path: read_model_checkpoint(path, FMT))
    job.model.load_state_dict(payload["model"])
    return train(job, schedule, out, Distributed(1), payload)


def weights(path) -> dict[str, torch.Tensor]:
    return read_model_checkpoint(path, FMT)["model"]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole")
    train(toy_job(), SCHEDULE, out, Distributed(1))
    return out


def test_a_run_logs_saves_best_and_last_and_drops_the_rate(uninterrupted):
    log = (uninterrupted / "log.csv").read_text().splitlines()
    assert log[0] == "step,split,lr,loss,samples_per_s,wall_s" and len(log) == 1 + 6 + 3
    last = read_model_checkpoint(uninterrupted / "last.pt", FMT)
    assert last["train_state"]["step"] == 6 and last["train_state"]["lr_drop_step"] == 4  # first step >= 0.6 * 6
    assert last["meta"]["metrics"]["val_step"] == 6 and last["config"] == {"size": 3}
    assert "train_state" not in read_model_checkpoint(uninterrupted / "best.pt", FMT)


@pytest.mark.parametrize("layout", ["current", "transporter_before_time_drop", "fit_before_common_training"])
def test_sigterm_saves_last_and_resume_continues_exactly(uninterrupted, tmp_path, layout):
    train(toy_job(sigterm_at=3), SCHEDULE, tmp_path, Distributed(1))
    payload = read_model_checkpoint(tmp_path / "last.pt", FMT)
    assert payload["train_state"]["step"] == 3
    state = payload["train_state"]
    if layout == "transporter_before_time_drop":  # train_state {optimizer, step, best_val, wall_s}
        del state["lr_drop_step"]
    elif layout == "fit_before_common_training":  # train_state {optimizer, step, best_val}, wall_s in the meta
        payload["train_state"] = {k: state[k] for k in ("optimizer", "step", "best_val")}
        payload["meta"] = {"fit": {}, "commit": None, "step": 3, "wall_s": 1.5, "val_loss": state["best_val"]}
    torch.save(payload, tmp_path / "last.pt")
    resume(tmp_path, toy_job())
    expected = weights(uninterrupted / "last.pt")
    assert all(torch.equal(weights(tmp_path / "last.pt")[k], expected[k]) for k in expected)
    assert read_model_checkpoint(tmp_path / "last.pt", FMT)["train_state"]["lr_drop_step"] == 4


def test_keep_every_keeps_weights_only_snapshots(tmp_path):
    train(toy_job(), replace(SCHEDULE, keep_every=3), tmp_path, Distributed(1))
    assert sorted(p.name for p in tmp_path.glob("step_*.pt")) == ["step_3.pt", "step_6.pt"]
    snapshot = read_model_checkpoint(tmp_path / "step_6.pt", FMT)
    assert "train_state" not in snapshot and snapshot["meta"]["step"] == 6
    assert all(torch.equal(snapshot["model"][k], v) for k, v in weights(tmp_path / "last.pt").items())


def test_time_limit_stops_validates_and_saves(tmp_path):
    train(toy_job(), replace(SCHEDULE, time_limit=1e-9), tmp_path, Distributed(1))
    last = read_model_checkpoint(tmp_path / "last.pt", FMT)
    assert last["train_state"]["step"] == 0 and last["meta"]["metrics"]["val_step"] == 0


def test_non_finite_loss_stops_the_run(tmp_path):
    def nan_loss(net, batch):
        loss = net(batch["x"]).sum() * float("nan")
        return loss, {"loss": float(loss.detach())}

    with pytest.raises(FloatingPointError, match="non-finite loss at step 0"):
        train(toy_job(loss=nan_loss), SCHEDULE, tmp_path, Distributed(1))


def test_previous_run_refuses_clearly(uninterrupted, tmp_path):
    read = lambda path: read_model_checkpoint(path, FMT)  # noqa: E731
    with pytest.raises(SystemExit, match="already holds a run"):
        previous_run(uninterrupted, False, read)
    with pytest.raises(SystemExit, match="nothing to resume"):
        previous_run(tmp_path, True, read)
    assert previous_run(tmp_path, True, read, required=False) is None
    (tmp_path / "last.pt").write_bytes((uninterrupted / "best.pt").read_bytes())
    with pytest.raises(SystemExit, match="weights only"):
        previous_run(tmp_path, True, read)
    (tmp_path / "last.pt").write_bytes(b"\x00garbage")
    with pytest.raises(SystemExit, match="not a readable checkpoint"):
        previous_run(tmp_path, True, read)
