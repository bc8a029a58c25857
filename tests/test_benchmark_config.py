"""The benchmark's options as one ``BenchmarkConfig``: the command line, ``run_benchmark``'s keywords and the run
folder's ``config.json`` agree, and each rule refuses a bad value in one line naming the field and its flag."""

import json
import pickle
from dataclasses import fields
from pathlib import Path

import pytest
from articulated_goal.eval.benchmark import run_benchmark
from articulated_goal.eval.benchmark.config import BenchmarkConfig, flag

EPISODE = {
    "split": "test_unseen",
    "categories": ["Box"],
    "episodes_per_category": 1,
    "camera_resolution": (160, 120),
    "seed": 3,
}
FLAGS = [
    "--split",
    "test_unseen",
    "--categories",
    "Box",
    "--episodes-per-category",
    "1",
    "--resolution",
    "160x120",
    "--seed",
    "3",
]


def _parsed(argv: list[str]) -> BenchmarkConfig:
    return BenchmarkConfig.from_args(run_benchmark.build_parser().parse_args(argv))


def test_every_field_is_a_flag_with_the_same_default():
    parsed = vars(run_benchmark.build_parser().parse_args(["--policy", "random-action"]))
    for f in fields(BenchmarkConfig):
        if f.init:
            assert f.name in parsed and flag(f.name) in run_benchmark.build_parser().format_help(), f.name
    assert _parsed(["--policy", "random-action"]) == BenchmarkConfig("random-action")


def test_the_command_line_the_keywords_and_config_json_agree(tmp_path):
    cli, api = tmp_path / "cli", tmp_path / "api"
    assert _parsed(["--policy", "random-action", *FLAGS, "--out", str(cli)]) == BenchmarkConfig(
        "random-action", out=str(cli), **EPISODE
    )
    run_benchmark.main(["--policy", "random-action", *FLAGS, "--out", str(cli), "--quiet"])
    run_benchmark.run_benchmark("random-action", out=api, **EPISODE)
    written = json.loads((cli / "config.json").read_text())
    assert written == json.loads((api / "config.json").read_text())
    config = BenchmarkConfig("random-action", **EPISODE)
    assert written == json.loads(json.dumps(config.folder_config(["test_unseen"], 1, None)))
    assert list(written) == [
        "policy",
        "checkpoint",
        "splits",
        "categories",
        "episodes_per_category",
        "seed",
        "shard",
        "env_kwargs",
        "asset_root",
        "assets",
        "keypoint_diagnostics",
        "protocol",
    ]  # as before


def test_the_recording_folder_is_resolved_when_the_config_is_made(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = BenchmarkConfig("random-action", out="run", video=2)
    assert config.recording == (str(tmp_path / "run" / "videos"), 2)
    monkeypatch.chdir(Path(tmp_path).parent)  # a worker elsewhere (a Ray actor) gets the config pickled
    assert pickle.loads(pickle.dumps(config)).recording == config.recording
    assert BenchmarkConfig("random-action", record="rec", record_episodes=1).recording == (
        str(tmp_path.parent / "rec"),
        1,
    )


@pytest.mark.parametrize(
    "options, message",
    [
        ({"policy": "telepathy"}, r"unknown policy 'telepathy'; valid policies: .*oracle"),
        ({"protocol": "slow"}, r"unknown protocol 'slow' \(--protocol\); valid: quick, full, umpnet"),
        ({"protocol": "umpnet"}, r"^the umpnet protocol .*--asset-root DIR"),
        ({"split": "test"}, r"unknown split 'test'; valid: test_seen"),
        ({"categories": ["Foo"]}, r"unknown category \['Foo'\] for split all"),
        ({"point_source": "lidar"}, r"unknown point_source 'lidar' \(--point-source\); valid: render, mesh"),
        ({"camera_resolution": (8000, 6000)}, r"camera_resolution \(--resolution\) must be .* from 16 to 2048 pixels"),
        (
            {"episodes_per_category": 0},
            r"episodes_per_category \(--episodes-per-category\) must be from 1 to 10,000, got 0",
        ),
        ({"workers": 0}, r"workers \(--workers\) must be at least 1, got 0"),
        ({"shard": (2, 2)}, r"shard \(--shard\) is \(i, n\) with 0 <= i < n, got \(2, 2\)"),
        ({"stall_timeout": 0.0}, r"stall_timeout \(--stall-timeout\) must be seconds above 0, got 0.0"),
        ({"connect_timeout": float("nan")}, r"connect_timeout \(--connect-timeout\) must be seconds above 0, got nan"),
        ({"video": 1, "record": "x"}, r"--video N stands for --record OUT/videos --record-episodes N"),
        ({"record_episodes": 1}, r"--record-episodes needs --record DIR"),
        ({"video": -1}, r"--video must be >= 0"),
        ({"executor": "dask"}, r"unknown executor 'dask'"),
        ({"address": "10.0.0.1:6379"}, r"it needs the ray executor"),
    ],
)
def test_each_rule_refuses_a_bad_value_in_one_line(options, message):
    options = {"policy": "random-action", **options}
    with pytest.raises(ValueError, match=message) as exc:
        BenchmarkConfig(**options)
    assert "\n" not in str(exc.value)


def test_the_command_line_refuses_what_the_config_refuses_as_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        run_benchmark.main(["--policy", "random-action", "--protocol", "umpnet", "--out", str(tmp_path / "run")])
    assert exc.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1].startswith("articulated-goal-benchmark: error: the umpnet protocol")
    assert not (tmp_path / "run").exists()
