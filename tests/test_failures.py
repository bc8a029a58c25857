"""eval/metrics/failures.py on a small synthetic run folder: one episode of each class, and an old record without
per-step fields; the keypoint-diagnostics columns per category and class."""

import json

import pytest
from articulated_goal.eval.metrics import failures


def _record(key, progress, on_target, success=False, joint="revolute", policy="keypoint", per_step=True):
    trajectory = [1.0] + [min(abs(1 - p), 1.0) for p in progress]
    record = {
        "key": key,
        "split": "test_seen",
        "category": "Microwave",
        "index": 0,
        "policy": policy,
        "joint_type": joint,
        "success": success,
        "trajectory": trajectory,
        "on_target_steps": sum(on_target),
        "steps": len(progress),
    }
    if per_step:
        record["per_step"] = [{"attached": True, "on_target": t, "progress": p} for p, t in zip(progress, on_target)]
    return record


EPISODES = {
    "success": _record("a", [0.5, 0.95], [True, True], success=True),
    "never_held": _record("b", [0.0] * 6, [False] * 6),
    "overshoot_past": _record("c", [0.6, 1.4, 1.4, 1.4, 1.4], [True] * 5),  # passed the goal and stayed there
    "overshoot_away": _record("d", [0.5, 0.8, 0.3, 0.3, 0.2, 0.1], [True] * 6, joint="prismatic"),
    "gave_up": _record("e", [0.2, 0.3, 0.3, 0.3, 0.3, 0.3], [True, True, False, False, False, False]),
    "out_of_steps": _record("f", [0.1, 0.2, 0.3, 0.4, 0.5], [True] * 5, joint="prismatic"),
    "other": _record("h", [0.1, 0.2, 0.3, 0.4, 0.5], [True] * 4 + [False]),
}


def test_each_class_is_recognized():
    for expected, record in EPISODES.items():
        assert failures.classify(record)[0] == expected.split("_past")[0].split("_away")[0], expected
    assert failures.classify(EPISODES["gave_up"]) == ("gave_up", True)
    assert failures.classify(EPISODES["never_held"]) == ("never_held", True)  # stalled, but never held first
    assert failures.classify(EPISODES["out_of_steps"]) == ("out_of_steps", False)


def test_old_records_without_per_step_fields_stay_readable():
    old = {
        k: _record(
            r["key"],
            [s["progress"] for s in r["per_step"]],
            [s["on_target"] for s in r["per_step"]],
            r["success"],
            r["joint_type"],
            per_step=False,
        )
        for k, r in EPISODES.items()
    }
    assert failures.classify(old["success"])[0] == "success"
    assert failures.classify(old["never_held"])[0] == "never_held"  # from on_target_steps
    assert failures.classify(old["overshoot_away"])[0] == "overshoot"  # ended worse than its best
    assert failures.classify(old["gave_up"])[0] == "gave_up"  # the trajectory stayed flat
    assert failures.classify(old["out_of_steps"])[0] == "unknown"  # was it still holding at the end? not recorded
    assert failures.classify(old["other"])[0] == "unknown"
    assert failures.classify({"success": False})[0] == "unknown"


def test_table_per_policy_and_joint_type_written_as_markdown_and_csv(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    records = list(EPISODES.values()) + [_record("g", [1.0], [True], success=True, policy="keypoint+")]
    (run / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    failures.main([str(run), "--out", str(tmp_path / "out")])
    rows = {(r["policy"], r["joint_type"]): r for r in failures.write_failures([str(run)], tmp_path / "out")}
    assert set(rows) == {
        ("keypoint", "prismatic"),
        ("keypoint", "revolute"),
        ("keypoint", "all"),
        ("keypoint+", "revolute"),
        ("keypoint+", "all"),
    }
    total = rows[("keypoint", "all")]
    assert total["episodes"] == 7 and total["overshoot"] == 2 and total["stalled_end"] == 2
    assert rows[("keypoint", "prismatic")]["out_of_steps"] == 1
    assert all(sum(r[c] for c in failures.CLASSES) == r["episodes"] for r in rows.values())
    assert (tmp_path / "out" / "failures.md").read_text().startswith("| policy | joint type |")
    assert (tmp_path / "out" / "failures.csv").read_text().splitlines()[0].startswith("policy,joint_type,episodes")


def test_a_record_given_twice_counts_once_and_two_different_records_of_an_episode_are_refused(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    records = list(EPISODES.values())
    (run / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in [*records, records[1]]))
    total = {r["joint_type"]: r for r in failures.write_failures([str(run), str(run)], tmp_path / "out")}["all"]
    assert total["episodes"] == 7 and total["never_held"] == 1  # the repeated line and the folder named twice
    other = tmp_path / "other"
    other.mkdir()
    (other / "episodes.jsonl").write_text(json.dumps({**records[1], "success": True}) + "\n")
    with pytest.raises(SystemExit, match="error: episode keypoint b appears with two different records"):
        failures.main([str(run), str(other), "--out", str(tmp_path / "out")])


def _diagnosed(record, ackd, ratio, category="Microwave", policy="keypoint"):
    """``record`` with the episode means that --keypoint-diagnostics writes."""
    return {
        **record,
        "category": category,
        "policy": policy,
        "keypoint_diagnostics": {
            "steps": 3,
            "keypoint_steps": 3,
            "ackd": ackd,
            "add": ackd / 2,
            "following": 1 - 2 * ackd,
            "chosen_error": 2 * ackd,
            "flow_direction_error_deg": 100 * ackd,
            "flow_away": ackd > 0.25,
            "flow_length_ratio": ratio,
            "drag_length_ratio": None,
        },
    }


def test_diagnostic_columns_per_category_and_class_skip_records_without_them(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    records = [
        _diagnosed(EPISODES["success"], 0.1, 1.0),
        _diagnosed(EPISODES["overshoot_past"], 0.2, 1.5),
        _diagnosed(EPISODES["overshoot_away"], 0.4, 3.0, category="Door"),
        _diagnosed({**EPISODES["success"], "key": "s2"}, 0.3, 9.0, category="Door"),
        EPISODES["never_held"],
    ]  # an old record: no diagnostics
    (run / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    out = tmp_path / "out"
    assert failures.write_failures([str(run)], out)[-1]["episodes"] == 5  # the failure table keeps every record
    rows = {(r["by"], r["group"]): r for r in failures.diagnostics_table(records)}
    assert list(rows) == [
        ("category", "Microwave"),
        ("category", "Door"),
        ("class", "success"),
        ("class", "overshoot"),
        ("all", "all"),
    ]  # benchmark order, then the classes' order
    assert rows[("all", "all")]["episodes"] == 4  # the record without diagnostics is left out
    assert rows[("category", "Microwave")]["ackd"] == pytest.approx(0.15)
    assert rows[("class", "overshoot")]["ackd"] == pytest.approx(0.3)
    assert rows[("class", "overshoot")]["add"] == pytest.approx(0.15)
    assert rows[("class", "success")]["chosen_error"] == pytest.approx(0.4)
    assert rows[("category", "Door")]["flow_direction_error_deg"] == pytest.approx(35)
    assert rows[("all", "all")]["flow_length_ratio"] == pytest.approx(2.25)  # the median of the episodes' medians
    assert rows[("all", "all")]["drag_length_ratio"] is None
    table = (out / "diagnostics.md").read_text()
    assert table.startswith(
        "| policy | by | group | episodes | ACKD | ADD | following | chosen error | direction error °"
    )
    assert "| keypoint | class | overshoot | 2 | 0.300 | 0.150 | 0.400 | 0.600 | 30.0 | 0.500 | 2.250 | — |" in table
    old = {
        **records[0],
        "keypoint_diagnostics": {k: v for k, v in records[0]["keypoint_diagnostics"].items() if k != "following"},
    }  # written before the field existed
    assert failures.diagnostics_table([old])[-1]["following"] is None
    assert (out / "diagnostics.csv").read_text().splitlines()[0].startswith("policy,by,group,episodes,ackd,add")


def test_no_diagnostics_table_without_diagnostics(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "episodes.jsonl").write_text(json.dumps(EPISODES["success"]) + "\n")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "diagnostics.md").write_text("an earlier run's\n")
    failures.write_failures([str(run)], tmp_path / "out")
    assert failures.diagnostics_table([EPISODES["success"]]) == []
    assert not (tmp_path / "out" / "diagnostics.md").exists()
