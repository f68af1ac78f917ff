"""Task and plan files: round trips and one clear message per malformed case."""

import copy
import json

import numpy as np
import pytest

from reconfig.core import generate
from reconfig.core.io import FormatError
from reconfig.core.task import (
    Plan,
    load_plan,
    load_suite,
    load_task,
    parse_task,
    save_plan,
    save_suite,
    save_task,
)

BASE = {
    "format": "reconfig-task/1",
    "name": "tiny",
    "bounds": 3,
    "roll_actions": False,
    "types": {"core": None, "camera": 4, "battery": None},
    "modules": [
        {"type": "core", "pos": [0, 0, 0], "pose": [0, 1, 2, 3, 4, 5]},
        {"type": "camera", "pos": [1, 0, 0]},
        {"type": "battery", "pos": [2, 0, 0]},
    ],
    "goal": [
        {"type": "core", "pos": [0, 0, 0]},
        {"type": "camera", "pos": [0, 1, 0], "facing": 4},
        {"type": "battery", "pos": [0, 2, 0]},
    ],
}


def edited(edit):
    data = copy.deepcopy(BASE)
    edit(data)
    return data


def test_base_is_valid():
    task = parse_task(BASE)
    assert task.n_modules == 3 and task.module_types == ("core", "camera", "battery")
    assert task.goal[1].facing == 4


CASES = {
    "format": (lambda d: d.update(format="reconfig-task/2"), "format: expected 'reconfig-task/1'"),
    "unknown key": (lambda d: d.update(colour="red"), "colour: unknown key"),
    "missing": (lambda d: d.pop("goal"), "goal: missing"),
    "bounds negative": (lambda d: d.update(bounds=-1), "bounds: must be >= 0"),
    "bounds type": (lambda d: d.update(bounds="8"), "bounds: expected an integer"),
    "roll type": (lambda d: d.update(roll_actions=1), "roll_actions: expected true or false"),
    "module key": (lambda d: d["modules"][1].update(colour=1), "modules[1].colour: unknown key"),
    "module type": (lambda d: d["modules"][1].update(type="laser"), "modules[1].type: unknown type 'laser'"),
    "pos length": (lambda d: d["modules"][2].update(pos=[2, 0]), "modules[2].pos: expected 3 integers"),
    "pos type": (lambda d: d["modules"][2].update(pos=[2, 0, 0.5]), "modules[2].pos[2]: expected an integer"),
    "out of bounds": (lambda d: d["modules"][2].update(pos=[4, 0, 0]), "modules[2].pos: [4, 0, 0] is outside bounds 3"),
    "bad pose": (lambda d: d["modules"][1].update(pose=[1, 0, 2, 3, 4, 5]), "modules[1].pose: "),
    "base off origin": (lambda d: d["modules"][0].update(pos=[0, 0, 1]), "modules[0].pos: module 0 is the fixed base"),
    "overlap": (lambda d: d["modules"][2].update(pos=[1, 0, 0]), "modules[2].pos: overlaps modules[1]"),
    "disconnected": (lambda d: d["modules"][2].update(pos=[3, 0, 0]), "modules: the structure is not face-connected"),
    "goal disconnected": (lambda d: d["goal"][2].update(pos=[0, 3, 0]), "goal: the goal is not face-connected"),
    "goal overlap": (lambda d: d["goal"][2].update(pos=[0, 1, 0]), "goal[2].pos: overlaps goal[1]"),
    "facing on plain type": (lambda d: d["goal"][2].update(facing=1), "goal[2].facing: type battery has no functional face"),
    "facing range": (lambda d: d["goal"][1].update(facing=6), "goal[1].facing: must be <= 5"),
    "no origin entry": (lambda d: d["goal"][0].update(pos=[0, 0, 1]) or d["goal"][1].update(pos=[0, 0, 2])
                        or d["goal"][2].update(pos=[0, 0, 3]), "goal: no entry at the origin"),
    "origin wrong type": (lambda d: d["goal"].__setitem__(0, {"type": "battery", "pos": [0, 0, 0]})
                          or d["goal"].__setitem__(2, {"type": "core", "pos": [0, 2, 0]}),
                          "goal[0].type: the origin holds module 0"),
    "type counts": (lambda d: d["goal"][2].update(type="camera"), "goal: type counts differ from modules: camera"),
    "unreachable facing": (lambda d: d["goal"][1].update(facing=0), "goal[1].facing: no movable camera module left that faces +x"),
    "types not object": (lambda d: d.update(types=["core"]), "types: expected a non-empty object"),
    "types face range": (lambda d: d["types"].update(camera=7), "types.camera: must be <= 5"),
    "empty modules": (lambda d: d.update(modules=[]), "modules: must hold at least one module"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_malformed_case_has_its_own_message(case):
    edit, expected = CASES[case]
    with pytest.raises(FormatError) as err:
        parse_task(edited(edit))
    assert str(err.value).startswith(expected), str(err.value)


def test_messages_are_distinct():
    messages = set()
    for edit, _ in CASES.values():
        with pytest.raises(FormatError) as err:
            parse_task(edited(edit))
        messages.add(str(err.value))
    assert len(messages) == len(CASES)


def test_unreachable_facing_is_fine_with_rolls():
    parse_task(edited(lambda d: d["goal"][1].update(facing=0) or d.update(roll_actions=True)))


def test_malformed_json_names_file_and_place(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"format": "reconfig-task/1",\n "name": }')
    with pytest.raises(FormatError) as err:
        load_task(path)
    assert str(err.value).startswith(f"{path}: not valid JSON") and "line 2" in str(err.value)


def test_field_errors_name_the_file(tmp_path):
    path = tmp_path / "t.json"
    path.write_text(json.dumps(edited(lambda d: d["goal"][2].update(facing=1))))
    with pytest.raises(FormatError, match=rf"^{path}: goal\[2\].facing"):
        load_task(path)


def test_task_round_trip(tmp_path):
    task = generate.scrambled_task(3, 9, 6, roll_actions=True).task
    save_task(task, tmp_path / "t.json")
    again = load_task(tmp_path / "t.json")
    assert again.to_dict() == task.to_dict()
    assert np.array_equal(again.positions, task.positions) and np.array_equal(again.rotations, task.rotations)


def test_plan_round_trip_keeps_extra_keys(tmp_path):
    plan = Plan("tiny", "astar", ((1, 0, 1, 0), (2, 1, 1, 0)), {"time_s": 0.5})
    save_plan(plan, tmp_path / "p.json")
    again = load_plan(tmp_path / "p.json")
    assert again == plan


def test_plan_errors(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"format": "reconfig-plan/1", "task": "x", "planner": "y", "actions": [[1, 0, 0]]}))
    with pytest.raises(FormatError, match=r"actions\[0\]: expected \[i, j, k, r\]"):
        load_plan(path)


def test_suite_round_trip(tmp_path):
    entries = generate.make_suite("scramble", 6, 3, seed=5, depth=4)
    save_suite("s", entries, tmp_path / "s.json")
    name, again = load_suite(tmp_path / "s.json")
    assert name == "s" and len(again) == 3
    for a, b in zip(entries, again):
        assert a.task.to_dict() == b.task.to_dict() and a.reference_plan == b.reference_plan
