"""One vocabulary across the console scripts: usage lines with the command's name, each help text once, the
former flag spellings as hidden aliases, and policies of other packages on ``--policy`` (MODULE:FACTORY or an
entry point)."""

import argparse
import configparser
import importlib
import re
import sys
from pathlib import Path

import pytest
from articulated_goal.eval.benchmark import registry

ROOT = Path(__file__).resolve().parents[1]
SETUP = configparser.ConfigParser()
SETUP.read(ROOT / "setup.cfg")
SCRIPTS = dict(
    tuple(part.strip() for part in line.split("="))
    for line in SETUP["options.entry_points"]["console_scripts"].strip().splitlines()
)
FORMER_NAMES = {"articulated-goal-train": "articulated-goal-train-transporter"}


def _main(target: str):
    module, func = target.split(":")
    return getattr(importlib.import_module(module), func)


@pytest.mark.parametrize("script", sorted(set(SCRIPTS) - set(FORMER_NAMES)))
def test_help_names_the_command_and_says_each_thing_once(script, capsys):
    with pytest.raises(SystemExit) as exit_:
        _main(SCRIPTS[script])(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith(f"usage: {script} "), text[:200]
    paragraphs = [p.strip() for p in text.split("\n\n") if len(p.strip()) > 40]
    assert len(paragraphs) == len(set(paragraphs)), "a help paragraph is printed twice"
    assert "python -m" not in text and not re.search(r"\bissue \d+", text, re.I)
    assert not re.search(r"python \S+\.py", text), "a pip user has console scripts, not the checkout's files"
    assert not re.search(r"default:? \S*docs/", text), "a default writes into the docs/ folder of the cwd"


class Parsed(Exception):
    pass


def _parsed(monkeypatch, main, argv) -> dict:
    """The namespace ``main(argv)`` parses, without running the command."""
    original = argparse.ArgumentParser.parse_args

    def capture(self, args=None, namespace=None):
        raise Parsed(vars(original(self, args, namespace)))

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    with pytest.raises(Parsed) as parsed:
        main(argv)
    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", original)
    return parsed.value.args[0]


TRAIN_ARGS = ["--data", "d", "--val-data", "v", "--out", "o"]
ALIASES = [  # (script, former spelling and value, the same in today's vocabulary, other arguments it needs)
    ("articulated-goal-train-transporter", ["--config", "cpu"], ["--preset", "cpu"], TRAIN_ARGS),
    ("articulated-goal-train-transporter", ["--max-steps", "7"], ["--steps", "7"], ["--preset", "cpu", *TRAIN_ARGS]),
    (
        "articulated-goal-train-transporter",
        ["--workers", "2"],
        ["--loader-workers", "2"],
        ["--preset", "cpu", *TRAIN_ARGS],
    ),
    ("articulated-goal-make-dataset", ["--points", "64"], ["--num-points", "64"], ["--split", "train", "--out", "o"]),
    (
        "articulated-goal-make-dataset",
        ["--camera-resolution", "80x60"],
        ["--resolution", "80x60"],
        ["--split", "train", "--out", "o"],
    ),
    (
        "articulated-goal-collect",
        ["--camera-resolution", "80x60"],
        ["--resolution", "80x60"],
        ["--out", "o", "--episodes", "1"],
    ),
    (
        "articulated-goal-collect",
        ["--steps", "2"],
        ["--interactions-per-episode", "2"],
        ["--out", "o", "--episodes", "1"],
    ),
    ("articulated-goal-contact-sheet", ["--per-category", "2"], ["--instances-per-category", "2"], []),
    ("articulated-goal-variety", ["--per-category", "2"], ["--instances-per-category", "2"], ["--out", "o"]),
    (
        "articulated-goal-make-dataset",
        ["--frames", "3"],
        ["--frames-per-sequence", "3"],
        ["--split", "train", "--out", "o"],
    ),
    ("articulated-goal-bench-env", ["--episodes", "3"], ["--episodes-per-resolution", "3"], []),
    ("articulated-goal-bench-transporter", ["--pairs", "3"], ["--pairs-per-preset", "3"], []),
    ("articulated-goal-train-sb3", ["--timesteps", "64"], ["--steps", "64"], ["--out", "o"]),
    ("articulated-goal-train-sb3", ["--envs", "1"], ["--workers", "1"], ["--out", "o"]),
    ("articulated-goal-benchmark", ["--camera-resolution", "80x60"], ["--resolution", "80x60"], ["--policy", "oracle"]),
    ("articulated-goal-keypoint-noise", ["--camera-resolution", "80x60"], ["--resolution", "80x60"], []),
    ("articulated-goal-env-lifecycle-memory", ["--camera-resolution", "80x60"], ["--resolution", "80x60"], []),
    ("articulated-goal-resolution-study", ["--resolutions", "640x480,80x60"], ["--resolution", "640x480,80x60"], []),
    ("articulated-goal-bench-env", ["--resolutions", "80x60"], ["--resolution", "80x60"], []),
    ("articulated-goal-bench-transporter", ["--presets", "cpu"], ["--preset", "cpu"], []),
    ("articulated-goal-bench-transporter", ["--train-steps", "3"], ["--steps", "3"], []),
    ("articulated-goal-bench-transporter", ["--batch", "2"], ["--batch-size", "2"], []),
]


@pytest.mark.parametrize("script, former, today, rest", ALIASES, ids=[f"{a[0]}{a[1][0]}" for a in ALIASES])
def test_a_former_spelling_parses_as_today_s_and_is_hidden(script, former, today, rest, monkeypatch, capsys):
    main = _main(SCRIPTS[script])
    assert _parsed(monkeypatch, main, [*former, *rest]) == _parsed(monkeypatch, main, [*today, *rest])
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert today[0] in text and former[0] not in re.findall(r"--[a-z0-9-]+", text)


def test_a_former_spelling_is_an_option_of_its_own_with_today_s_type_and_choices(capsys):
    from articulated_goal.common.cli import command_parser, old_spelling

    parser = command_parser("A tool.", "tool")
    parser.add_argument("--level", type=int, choices=[1, 2], required=True)
    old_spelling(parser, "--level", "--grade")
    assert parser.options["--grade"] is not parser.options["--level"]  # added by add_argument, not an alias entry
    assert parser.parse_args(["--grade", "2"]).level == parser.parse_args(["--level", "2"]).level == 2
    for argv, message in (
        (["--grade", "3"], "argument --grade: invalid choice: 3"),
        (["--grade", "x"], "argument --grade: invalid int value: 'x'"),
        ([], "the following arguments are required: --level"),
    ):  # required, by either spelling
        with pytest.raises(SystemExit):
            parser.parse_args(argv)
        assert message in capsys.readouterr().err
    with pytest.raises(argparse.ArgumentError, match="conflicting option string: --level"):
        old_spelling(parser, "--grade", "--level")
    with pytest.raises(ValueError, match="--rank is not an option of tool"):
        old_spelling(parser, "--rank", "--position")


COUNTED = ("episodes", "pairs", "interactions", "instances", "sequences", "frames", "limit")  # --<what>[-per-<unit>]


def test_count_flags_are_named_alike_in_every_script(capsys):
    """A count is ``--<what>`` in all or ``--<what>-per-<unit>``, and ``--steps`` the steps of a whole run."""
    for script in sorted(set(SCRIPTS) - set(FORMER_NAMES)):
        with pytest.raises(SystemExit):
            _main(SCRIPTS[script])(["--help"])
        text = capsys.readouterr().out
        for flag in set(re.findall(r"--[a-z0-9-]*per-[a-z-]+", text)):
            assert re.fullmatch(rf"--({'|'.join(COUNTED)})-per-[a-z]+", flag), (script, flag)
        steps = re.search(r"\n  --steps \S+\s+(.*?)(?=\n  -)", text, re.S)
        assert steps is None or "per episode" not in steps.group(1), (script, steps.group(1))


def test_the_former_name_of_the_transporter_trainer_still_runs_it():
    for former, today in FORMER_NAMES.items():
        assert SCRIPTS[former] == SCRIPTS[today]


# ------------------------------------------------------------------------------------------------ plugins
PLUGIN = """
from test_library import StayPut  # a short, deterministic policy (tests/ is on sys.path under pytest)


def make(env, checkpoint, seed):
    return StayPut()


NOT_A_FACTORY = 3


def takes_two(env, checkpoint):
    return StayPut()


def returns_a_string(env, checkpoint, seed):
    return "not a policy"
"""


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    (tmp_path / "my_policies.py").write_text(PLUGIN)
    (tmp_path / "broken_policies.py").write_text("raise RuntimeError('this plugin needs a GPU')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    sys.modules.pop("my_policies", None)


def test_policy_module_factory_runs_on_the_benchmark_cli(plugin, tmp_path):
    from articulated_goal.eval.benchmark.run_benchmark import main

    main(
        [
            "--policy",
            "my_policies:make",
            "--split",
            "test_unseen",
            "--categories",
            "Door",
            "--episodes-per-category",
            "1",
            "--resolution",
            "160x120",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    assert "| Door | 1 |" in (tmp_path / "run" / "summary.md").read_text()


def test_a_policy_entry_point_is_found_by_its_name(plugin):
    dist = plugin / "my_policies-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-policies\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(f"[{registry.PLUGIN_GROUP}]\npress-first = my_policies:make\n")
    entry = registry.policy_entry("press-first")
    assert entry.factory is importlib.import_module("my_policies").make


@pytest.mark.parametrize(
    "name, message",
    [
        ("no_such_module:make", "cannot import 'no_such_module'"),
        ("my_policies:missing", "has no 'missing'"),
        ("my_policies:NOT_A_FACTORY", "neither a PolicyEntry nor a factory"),
        (":make", "MODULE:FACTORY"),
        ("no-such-policy", "MODULE:FACTORY"),
    ],
)
def test_a_bad_plugin_name_says_what_is_wrong(plugin, name, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        registry.policy_entry(name)


@pytest.mark.parametrize(
    "name, message",
    [
        (".my_policies:make", "--policy '.my_policies:make': '.my_policies' is a relative module name"),
        (
            "broken_policies:make",
            (
                "--policy 'broken_policies:make': importing 'broken_policies' raised RuntimeError: "
                "this plugin needs a GPU"
            ),
        ),
        (
            "my_policies:takes_two",
            (
                "policy 'my_policies:takes_two': the factory my_policies.takes_two(env, checkpoint) "
                "cannot be called as factory(env, checkpoint, seed)"
            ),
        ),
        (
            "my_policies:returns_a_string",
            (
                "the policy factory my_policies.returns_a_string (plugin "
                "my_policies:returns_a_string) returned a str, which lacks the Policy methods"
            ),
        ),
    ],
)
def test_a_broken_plugin_is_one_line_naming_it_and_the_problem(plugin, name, message, tmp_path, capsys):
    from articulated_goal.eval.benchmark.run_benchmark import main

    with pytest.raises(SystemExit) as exc:
        main(
            [
                "--policy",
                name,
                "--split",
                "test_unseen",
                "--categories",
                "Door",
                "--episodes-per-category",
                "1",
                "--resolution",
                "64x48",
                "--out",
                str(tmp_path / "run"),
            ]
        )
    assert exc.value.code != 0
    err = capsys.readouterr().err
    said = str(exc.value.code) if isinstance(exc.value.code, str) else err.strip().splitlines()[-1]
    assert message in said and "\n" not in said.strip(), said
    assert "Traceback" not in err


# ------------------------------------------------------------------------------------------------ logging
@pytest.mark.parametrize("script", sorted(set(SCRIPTS) - set(FORMER_NAMES)))
def test_every_script_takes_quiet_and_verbose(script, capsys):
    with pytest.raises(SystemExit):
        _main(SCRIPTS[script])(["--help"])
    assert {"--quiet", "--verbose"} <= set(re.findall(r"--[a-z0-9-]+", capsys.readouterr().out))


def test_quiet_silences_compare_and_verbose_adds_its_debug_lines(tmp_path, capsys):
    from test_compare import _run

    compare_main = _main(SCRIPTS["articulated-goal-compare"])
    runs = [_run(tmp_path / "a", "oracle", None, [True]), _run(tmp_path / "b", "oracle", "/data", [True, False])]
    compare_main([*runs, "--out", str(tmp_path / "out"), "--quiet"])
    quiet = capsys.readouterr()
    assert quiet.out == "" and "warning: the runs differ in asset trees" in quiet.err  # warnings stay
    assert (tmp_path / "out" / "comparison.md").is_file()  # the files are written all the same
    compare_main([*runs, "--out", str(tmp_path / "out")])
    normal = capsys.readouterr()
    assert "| a (oracle) |" in normal.out and "debug:" not in normal.err
    compare_main([*runs, "--out", str(tmp_path / "out"), "--verbose"])
    verbose = capsys.readouterr()
    assert (
        verbose.out == normal.out
        and f"debug: articulated_goal.eval.metrics.compare: {runs[1]}: 2 episodes" in verbose.err
    )


def test_quiet_silences_collect_and_its_progress_bar_and_verbose_adds_debug_lines(tmp_path, capsys):
    collect_main = _main(SCRIPTS["articulated-goal-collect"])
    args = [
        "--out",
        str(tmp_path),
        "--episodes",
        "1",
        "--interactions-per-episode",
        "1",
        "--num-points",
        "64",
        "--resolution",
        "80x60",
    ]
    collect_main([*args, "--quiet"])
    quiet = capsys.readouterr()
    assert quiet.out == "" and quiet.err == "" and (tmp_path / "ep_000000.npz").is_file()
    collect_main([*args, "--verbose"])
    verbose = capsys.readouterr()
    assert "collecting 0 episodes (1 already in" in verbose.out
    assert "debug: articulated_goal.common.jobs: " in verbose.err and "collect_config.json" in verbose.err


# ------------------------------------------------------------------------------------------------ --device
TRAINERS = [
    "articulated-goal-train-transporter",
    "articulated-goal-train-inverse",
    "articulated-goal-train-where2act",
    "articulated-goal-train-umpnet",
    "articulated-goal-train-sb3",
]
TRAINER_ARGS = {
    "articulated-goal-train-transporter": ["--preset", "cpu", *TRAIN_ARGS],
    "articulated-goal-train-sb3": ["--out", "o"],
}


@pytest.mark.parametrize("script", TRAINERS)
def test_every_trainer_takes_a_device_and_refuses_one_it_lacks_by_name(script, monkeypatch, capsys):
    import torch

    main = _main(SCRIPTS[script])
    rest = TRAINER_ARGS.get(script, ["--data", "d", "--out", "o"])
    assert _parsed(monkeypatch, main, [*rest, "--device", "cpu"])["device"] == "cpu"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(SystemExit):
        main([*rest, "--device", "cuda"])
    assert "--device: 'cuda': no CUDA device on this machine" in capsys.readouterr().err
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert _parsed(monkeypatch, main, [*rest, "--device", "cuda:1"])["device"] == "cuda:1"
    for bad, message in (
        ("cuda:2", "this machine has 2 CUDA device(s), cuda:0 to cuda:1"),
        ("gpu", "a device is cpu, cuda or cuda:N, got 'gpu'"),
    ):
        with pytest.raises(SystemExit):
            main([*rest, "--device", bad])
        assert message in capsys.readouterr().err
