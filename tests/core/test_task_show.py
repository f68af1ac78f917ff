"""``reconfig task show``: its counts equal the rules reference, and its time grows about linearly
with the structure (not with bounds)."""

import itertools
import time

import pytest

from reconfig import cli
from reconfig.core import generate, rules
from reconfig.core.describe import _labels, legal_move_count, satisfied_entries
from reconfig.core.task import parse_task, save_task


def block_task(side: int, bounds: int, hollow: bool = False, types=("s",)):
    """A cube of side**3 modules (minus its centre when hollow) whose goal is where it stands."""
    cells = [c for c in itertools.product(range(side), repeat=3)
             if not (hollow and all(x == side // 2 for x in c))]
    modules = [{"type": types[n % len(types)], "pos": list(c)} for n, c in enumerate(cells)]
    return parse_task({"format": "reconfig-task/1", "name": f"block-{side}", "bounds": bounds,
                       "types": {t: None for t in types}, "modules": modules,
                       "goal": [{"type": m["type"], "pos": m["pos"]} for m in modules]})


@pytest.mark.parametrize("seed", range(12))
def test_counts_equal_the_rules_reference(seed):
    kind = "scramble" if seed % 2 else "independent"
    entry = generate.make_suite(kind, 4 + seed % 7, 1, seed, depth=5, bounds=1 + seed % 4,
                                roll_actions=seed % 3 == 0)[0]
    task, state = entry.task, rules.State.of(entry.task)
    assert legal_move_count(task, state) == rules.legal_mask(task, state).sum()
    assert satisfied_entries(task, state) == [rules.entry_satisfied(task, state, g) for g in range(len(task.goal))]


@pytest.mark.parametrize("bounds", [2, 3])
def test_enclosed_cell_counts_as_the_rules_say(bounds):
    task = block_task(3, bounds, hollow=True)  # the centre is enclosed: only its neighbours may enter it
    state = rules.State.of(task)
    assert legal_move_count(task, state) == rules.legal_mask(task, state).sum() > 0


def test_labels_are_distinct_single_characters_for_any_names():
    names = ["ß", "ss", "SS", "\u00e9", "e\u0301", " x", "\u200b", "A", "a", *(f"t{n}" for n in range(120))]
    task = block_task(2, 3, types=tuple(names[:8]))
    labels = _labels(task)
    assert len(set(labels.values())) == len(labels) and all(len(c) == 1 and c.isprintable() for c in labels.values())
    many = parse_task({"format": "reconfig-task/1", "name": "many", "bounds": 200,
                       "types": {t: None for t in names},
                       "modules": [{"type": t, "pos": [n, 0, 0]} for n, t in enumerate(names)],
                       "goal": [{"type": t, "pos": [n, 0, 0]} for n, t in enumerate(names)]})
    labels = _labels(many)
    assert len(set(labels.values())) == len(names) and "." not in labels.values()


def test_show_time_is_bounded_by_the_structure(tmp_path, capsys):
    """N = 1000 (a 10-cube) with bounds 100000 shows in seconds (the quadratic version took 126 s)."""
    seconds = {}
    for side in (5, 10):
        save_task(block_task(side, 100_000), tmp_path / f"b{side}.json")
        start = time.perf_counter()
        assert cli.main(["task", "show", str(tmp_path / f"b{side}.json")]) == 0
        seconds[side] = time.perf_counter() - start
    out = capsys.readouterr().out
    assert "legal moves now:" in out and "z = 9" in out
    assert seconds[10] < 20 * seconds[5] + 1.0, seconds  # 8x the modules: about 8x the time, not 64x
