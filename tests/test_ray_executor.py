"""common/ray_executor.py on a Ray cluster of this machine (127.0.0.1 only): the job runner's tasks give what the
local executor gives, a task whose worker is killed runs again and counts once, a benchmark whose worker is killed
writes the records of a local run; without Ray, the ray executor is one line naming the extra."""

import functools
import importlib.util
import os
import signal
import sys
import time

import psutil
import pytest
from articulated_goal.common.executor import Worker, WorkerDied, WorkerStalled
from articulated_goal.common.jobs import JsonlLog, check_executor, run_tasks
from articulated_goal.eval.benchmark import run_benchmark
from articulated_goal.eval.benchmark.registry import POLICIES, policy_entry, register_policy
from articulated_goal.eval.metrics.summary import read_episodes

needs_ray = pytest.mark.skipif(
    importlib.util.find_spec("ray") is None, reason="Ray is not installed: pip install 'articulated-goal[ray]'"
)
EXTRA = "pip install 'articulated-goal[ray]'"


def test_without_ray_the_ray_executor_is_one_line_naming_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError, as where it is not installed
    with pytest.raises(ValueError, match=r"pip install 'articulated-goal\[ray\]'"):
        check_executor("ray")
    with pytest.raises(ValueError, match=r"pip install 'articulated-goal\[ray\]'"):
        run_benchmark.run_benchmark("random-action", categories=["Box"], executor="ray", out=tmp_path / "api")
    assert not (tmp_path / "api").exists()  # refused before the folder is touched
    with pytest.raises(SystemExit):
        run_benchmark.main(["--policy", "random-action", "--executor", "ray", "--out", str(tmp_path / "cli")])
    assert capsys.readouterr().err.splitlines()[-1].endswith(EXTRA)


TOOLS = {
    "run_benchmark": ["--policy", "random-action"],
    "run_perception": ["--detector", "random", "--split", "test_seen"],
    "collect": ["--out", "o", "--episodes", "1"],
    "make_dataset": ["--split", "train", "--out", "o"],
}


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_every_job_tool_takes_the_executor_flags(tool, monkeypatch, tmp_path, capsys):
    from articulated_goal.baselines import collect
    from articulated_goal.eval.benchmark import run_perception
    from articulated_goal.transporter import make_dataset

    main = {
        "run_benchmark": run_benchmark.main,
        "run_perception": run_perception.main,
        "collect": collect.main,
        "make_dataset": make_dataset.main,
    }[tool]
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(SystemExit):
        main([*TOOLS[tool], "--executor", "ray", "--address", "auto"])
    assert capsys.readouterr().err.splitlines()[-1].endswith(EXTRA)
    assert not any(tmp_path.iterdir())  # refused before anything is written


def test_an_address_needs_the_ray_executor(capsys):
    with pytest.raises(SystemExit):
        run_benchmark.main(["--policy", "random-action", "--address", "10.0.0.1:6379"])
    assert "it needs the ray executor" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown executor 'dask'"):
        check_executor("dask")


NO_CLUSTER = """
import os, sys
os.environ.pop("RAY_ADDRESS", None)
os.environ["RAY_TMPDIR"] = sys.argv[1]  # where Ray looks for this machine's cluster: none there
from articulated_goal.common.jobs import run_tasks
from tests.test_jobs import Square
try:
    list(run_tasks(Square(), [1], executor="ray", address="auto"))
except ValueError as exc:
    print(exc)
"""


NOTHING_LISTENS = """
import subprocess, sys, time
t0 = time.monotonic()
proc = subprocess.run([sys.executable, "eval/run_benchmark.py", "--policy", "random-action", "--executor", "ray",
                       "--address", "127.0.0.1:1", "--connect-timeout", "3", "--out", sys.argv[1]],
                      capture_output=True, text=True)
print(f"rc {proc.returncode} in {time.monotonic() - t0:.0f} s")
print(proc.stderr.strip().splitlines()[-1])
print("Traceback" in proc.stderr)
"""


@needs_ray
def test_an_address_where_nothing_answers_gives_up_after_the_connect_timeout(tmp_path, run_script):
    """Ray retries such an address forever (the run had not ended after 300 s, its config.json written); the join
    gives up after --connect-timeout with one line, before the run folder is made."""
    out = run_script(NOTHING_LISTENS, str(tmp_path / "run"), timeout=90).splitlines()
    rc, seconds = out[-3].split()[1], int(out[-3].split()[3])
    assert rc == "2" and 3 <= seconds < 30, out
    assert out[-2].startswith(
        "articulated-goal-benchmark: error: cannot join the Ray cluster at 127.0.0.1:1: no "
        "answer within 3 s (--connect-timeout); 127.0.0.1:1: Connection refused"
    ), out
    assert out[-1] == "False" and not (tmp_path / "run").exists()


@needs_ray
def test_an_address_without_a_cluster_is_one_line_of_error(tmp_path, run_script):
    out = run_script(NO_CLUSTER, str(tmp_path), timeout=120)
    assert out.splitlines()[-1].startswith("cannot join the Ray cluster at auto: Could not find any running Ray")


@pytest.fixture(scope="module")
def cluster():
    """One local cluster for the module (it takes seconds to start); the runs below join it."""
    ray = pytest.importorskip("ray", reason=f"Ray is not installed: {EXTRA}")
    from articulated_goal.common.ray_executor import connect

    # this module's workers and policy go to the actors by value: pytest imported it under a name they cannot import
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    connect(workers=2)
    yield ray
    ray.shutdown()


JOIN = """
import sys
from articulated_goal.common.jobs import join_cluster, run_tasks
from tests.test_jobs import Square
join_cluster("ray", sys.argv[1], 60)
print(sorted(run_tasks(Square(), range(4), workers=2, executor="ray", address=sys.argv[1])))
"""


def test_a_cluster_at_an_address_is_joined_within_the_connect_timeout(cluster, run_script, monkeypatch):
    """The bounded join (a probe, then ``ray.init`` in a thread) reaches a cluster that is there and runs its tasks;
    the joiner keeps the loopback address as this module's cluster does (docs/ray.md)."""
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    out = run_script(JOIN, cluster.get_runtime_context().gcs_address, timeout=120)
    assert out.strip().splitlines()[-1] == "[1, 2, 5, 10]", out


class Square(Worker):
    def setup(self) -> None:
        self.offset = 1

    def __call__(self, task: int) -> dict:
        return {"key": str(task), "value": task * task + self.offset}


class KilledOnFirstTry(Worker):
    """Square's records; the process that draws task ``victim`` kills itself (kill -9) in the middle of it, on the
    first try only (``marker`` records that it happened) or on every try (``marker`` None)."""

    def __init__(self, victim: int, marker: str | None) -> None:
        self.victim, self.marker = victim, marker

    def __call__(self, task: int) -> dict:
        if task == self.victim and (self.marker is None or _first_time(self.marker)):
            os.kill(os.getpid(), signal.SIGKILL)
        return {"key": str(task), "value": task * task + 1}


def _first_time(marker: str) -> bool:
    """Create ``marker``; whether this call did (so only one process of a run does)."""
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL))
    except FileExistsError:
        return False
    return True


class Fails(Worker):
    def __call__(self, task: int) -> int:
        raise ValueError(f"task {task} is bad")


@needs_ray
def test_the_local_cluster_is_on_the_loopback_address_alone(cluster):
    assert [node["NodeManagerAddress"] for node in cluster.nodes()] == ["127.0.0.1"]
    listening = {
        c.laddr.ip
        for p in psutil.Process().children(recursive=True)
        for c in p.net_connections("inet")
        if c.status == psutil.CONN_LISTEN
    }
    assert listening and listening <= {"127.0.0.1", "::ffff:127.0.0.1"}  # its servers: GCS, raylet, workers


@needs_ray
def test_ray_gives_the_results_of_the_local_executor(cluster):
    ray_records = list(run_tasks(Square(), range(6), workers=2, executor="ray"))
    assert sorted(ray_records, key=lambda r: int(r["key"])) == list(run_tasks(Square(), range(6)))


@needs_ray
def test_a_task_whose_worker_is_killed_runs_again_and_is_written_once(cluster, tmp_path):
    marker = tmp_path / "killed"
    with JsonlLog(tmp_path / "log.jsonl") as log:
        for record in run_tasks(KilledOnFirstTry(3, str(marker)), range(6), workers=2, executor="ray"):
            log.append(record)
    assert marker.exists()  # the worker was killed
    assert sorted(int(r["key"]) for r in log.records()) == list(range(6))  # each task once, none lost
    assert all(r["value"] == int(r["key"]) ** 2 + 1 for r in log.records())


@needs_ray
def test_a_task_that_kills_every_worker_ends_the_run_once_the_others_are_done(cluster):
    from articulated_goal.common.ray_executor import ATTEMPTS

    done = []
    with pytest.raises(WorkerDied, match=f"1 task.s. lost their Ray worker {ATTEMPTS} times .* 5 of 6 finished"):
        for record in run_tasks(KilledOnFirstTry(2, None), range(6), workers=2, executor="ray"):
            done.append(int(record["key"]))
    assert sorted(done) == [0, 1, 3, 4, 5]


@needs_ray
def test_a_task_error_is_raised_as_itself(cluster):
    with pytest.raises(ValueError, match="^task 0 is bad$"):
        list(run_tasks(Fails(), [0], executor="ray"))


class FailsToSetUp(Worker):
    def setup(self) -> None:
        raise RuntimeError("no env here")


@needs_ray
def test_a_failed_setup_is_raised_at_once_not_rerun(cluster):
    with pytest.raises(RuntimeError, match="^no env here$"):
        list(run_tasks(FailsToSetUp(), range(4), workers=2, executor="ray"))


class KilledInFirstAct:
    """A policy's wrapper whose process kills itself (kill -9) in its first action of the run (``marker``)."""

    def __init__(self, policy, marker: str) -> None:
        self.policy, self.marker = policy, marker

    def seed(self, seed: int) -> None:
        self.policy.seed(seed)

    def reset(self, obs, info) -> None:
        self.policy.reset(obs, info)

    def act(self, obs):
        if _first_time(self.marker):
            os.kill(os.getpid(), signal.SIGKILL)
        return self.policy.act(obs)


def killed_once(env, checkpoint, seed, marker):
    return KilledInFirstAct(policy_entry("random-action").factory(env, checkpoint, seed), marker)


@needs_ray
@pytest.mark.slow
def test_a_ray_benchmark_with_a_killed_worker_writes_the_records_of_a_local_run(cluster, tmp_path):
    marker = tmp_path / "killed"
    name = "random-action-killed-once"
    register_policy(name, functools.partial(killed_once, marker=str(marker)), policy_entry("random-action").env_kwargs)
    kwargs = dict(
        split="test_unseen",
        categories=["Box", "KitchenPot", "Door"],
        episodes_per_category=1,
        camera_resolution=(160, 120),
    )
    try:
        marker.touch()  # the local run kills nothing
        run_benchmark.run_benchmark(name, out=tmp_path / "local", **kwargs)
        marker.unlink()
        run_benchmark.run_benchmark(name, out=tmp_path / "ray", executor="ray", workers=2, **kwargs)
    finally:
        POLICIES.pop(name)  # the tests after this module see the built-in policies alone
    assert marker.exists()  # a worker was killed mid-episode

    def records(folder):
        return {r["key"]: {k: v for k, v in r.items() if k != "wall_s"} for r in read_episodes(folder)}

    lines = (tmp_path / "ray" / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 3 and records(tmp_path / "ray") == records(tmp_path / "local")


@needs_ray
@pytest.mark.slow
def test_the_file_per_task_tools_on_ray_write_the_files_of_a_local_run(cluster, tmp_path):
    import numpy as np
    from articulated_goal.baselines import collect
    from articulated_goal.transporter import make_dataset
    from articulated_goal.transporter.sequences import list_sequences

    tiny = dict(episodes=2, steps=2, seed=5, num_points=256, resolution=(160, 120))
    collect.collect(tmp_path / "local", **tiny)
    collect.collect(tmp_path / "ray", executor="ray", workers=2, **tiny)
    sequences = [
        "--split",
        "test_seen",
        "--categories",
        "Laptop",
        "--sequences-per-instance",
        "1",
        "--frames",
        "2",
        "--points",
        "512",
        "--camera-resolution",
        "160x120",
        "--shard",
        "0/3",
    ]
    make_dataset.main([*sequences, "--out", str(tmp_path / "seq-local")])
    make_dataset.main([*sequences, "--out", str(tmp_path / "seq-ray"), "--executor", "ray", "--workers", "2"])
    pairs = [(tmp_path / "local" / f"ep_{i:06d}.npz", tmp_path / "ray" / f"ep_{i:06d}.npz") for i in range(2)]
    local_seqs = list_sequences(tmp_path / "seq-local")
    assert len(local_seqs) == 2
    pairs += [(path, tmp_path / "seq-ray" / path.relative_to(tmp_path / "seq-local")) for path in local_seqs]
    for a, b in pairs:
        with np.load(a) as x, np.load(b) as y:
            assert sorted(x) == sorted(y) and all(np.array_equal(x[k], y[k]) for k in x)


class HangsOnTask(Worker):
    """Returns its task; task ``victim`` never ends (a worker stuck in a deadlock)."""

    def __init__(self, victim: int) -> None:
        self.victim = victim

    def __call__(self, task: int) -> int:
        if task == self.victim:
            time.sleep(3600)
        return task


@needs_ray
def test_a_task_stuck_on_its_actor_ends_the_run_after_the_stall_timeout(cluster):
    results = []
    with pytest.raises(
        WorkerStalled,
        match=r"the Ray worker on task 1 made no progress since .* more than the stall "
        r"timeout of 5 s\) with 3 of 4 tasks finished",
    ):
        for result in run_tasks(HangsOnTask(1), range(4), workers=2, executor="ray", stall_timeout=5):
            results.append(result)
    assert sorted(results) == [0, 2, 3]
