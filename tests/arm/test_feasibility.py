"""Arm-feasibility mask: shaped like the env's action mask, a necessary condition of a single
transfer (the handling, without relays, executes none of the moves it masks out), usable as the
env's optional arm mask (TOML ``env.arm_mask``); arm-aware planning and replanning."""

import dataclasses

import jax
import numpy as np
import pytest

from envs import env as envs_env
from reconfig.arm import collision, feasibility, handling, recorder
from reconfig.arm.motion import executed_actions, load_motion, replans
from reconfig.cli import main
from reconfig.commands import planners
from reconfig.core import generate, rules
from reconfig.core.successors import MoveModel
from reconfig.core.task import Plan, parse_task, save_plan, save_task
from reconfig.plan.greedy import greedy
from reconfig.plan.search import PlanResult

MASK = jax.jit(feasibility.feasibility_mask, static_argnums=2)


@pytest.fixture(scope="module")
def scrambled():
    entry = generate.scrambled_task(0, 12, 6)
    task = entry.task
    mask = np.asarray(MASK(task.positions, task.rotations, 1))
    legal = rules.legal_mask(task, rules.State(task.positions, task.rotations)).reshape(-1)
    return task, mask, legal


def test_shape_and_some_moves_masked(scrambled):
    task, mask, legal = scrambled
    assert mask.shape == (int(np.prod(rules.action_shape(task))),) and mask.dtype == bool
    assert 0 < int((legal & ~mask).sum()) < int(legal.sum())


def test_masked_moves_are_not_executable_by_one_transfer(scrambled):
    task, mask, legal = scrambled
    masked = np.nonzero(legal & ~mask)[0][:4]
    kept = np.nonzero(legal & mask)[0][:2]
    for a in masked:
        motion = handling.execute_plan(task, [rules.unflatten(task, int(a))], max_relays=0)
        assert not motion.report[0]["executable"], motion.report[0]
    assert any(
        handling.execute_plan(task, [rules.unflatten(task, int(a))], max_relays=0).report[0]["executable"] for a in kept
    )


def test_roll_actions_shape():
    entry = generate.scrambled_task(1, 5, 3, roll_actions=True)
    task = entry.task
    mask = np.asarray(MASK(task.positions, task.rotations, 4))
    assert mask.shape == (5 * 5 * 6 * 4,)
    assert mask.any()


def test_env_applies_the_mask(scrambled):
    task, mask, legal = scrambled
    env = envs_env.from_task(task, arm_mask_fn=feasibility.arm_mask_fn(task.roll_actions))
    _, timestep = jax.jit(env.reset)(jax.random.PRNGKey(0))
    np.testing.assert_array_equal(np.asarray(timestep.observation.action_mask), legal & mask)


def line_task(n: int):
    """A straight line of ``n`` modules along x; the goal moves the far end to x = -1."""
    data = {
        "format": "reconfig-task/1", "name": f"line-{n}", "bounds": 12,
        "types": {"core": None, "structure": None},
        "modules": [{"type": "core" if m == 0 else "structure", "pos": [m, 0, 0]} for m in range(n)],
        "goal": [{"type": "core", "pos": [0, 0, 0]}]
        + [{"type": "structure", "pos": [m, 0, 0]} for m in range(1, n - 1)]
        + [{"type": "structure", "pos": [-1, 0, 0]}],
    }
    return parse_task(data)


def test_mask_relation_to_the_handling_on_every_legal_move():
    # the documented relation: every move the handling executes in one transfer is kept (the
    # mask is a necessary condition); moves it masks out are all beyond one transfer here
    task = line_task(5)
    state = rules.State.of(task)
    legal = np.flatnonzero(rules.legal_mask(task, state).reshape(-1))
    mask = np.asarray(MASK(task.positions, task.rotations, 1))
    verdicts = {}
    for a in legal:
        try:
            handling.handle_move(task, state, rules.unflatten(task, int(a)), handling.initial_arm(state),
                                 recorder.Recorder(0.05), 0, max_relays=0)
            verdicts[int(a)] = True
        except collision.HandlingError:
            verdicts[int(a)] = False
    executed = {a for a, ok in verdicts.items() if ok}
    kept = {int(a) for a in legal if mask[a]}
    assert executed <= kept  # necessary condition
    assert len(kept) < len(legal) and executed  # both kinds occur on this task
    assert kept - executed == set()  # and exact on this one (optimistic elsewhere: walking, carry, links)
    # relays: the arm-aware model keeps a move the mask drops exactly when the handling gets it
    # through with one relay (on this task: every such move)
    model = feasibility.ArmAwareModel(task)
    cells, rots = model.start()
    relayed = [int(a) for a in legal if not mask[a] and model.relayed(cells, rots, rules.unflatten(task, int(a)))]
    assert relayed
    for a in relayed:
        _arm, _after, report = handling.handle_move(task, state, rules.unflatten(task, a), handling.initial_arm(state),
                                                    recorder.Recorder(0.05), 0, max_relays=1)
        assert report.relays == 1
    # handling.plans (transfer planning, walks left out) passes every move the handling did with
    # at most one relay, and none that neither the mask nor a relay keeps
    assert all(handling.plans(task, state, rules.unflatten(task, a)) for a in executed | set(relayed))
    assert not any(handling.plans(task, state, rules.unflatten(task, int(a)))
                   for a in set(int(x) for x in legal) - kept - set(relayed))


def test_greedy_takes_the_options_the_model_confirms_first():
    # a model's confirmed check (ArmAwareModel: handling.plans) reorders greedy's options: a
    # rejected first move is taken only after the confirmed ones
    task = generate.scrambled_task(1, 6, 4).task

    class Rejecting(MoveModel):
        rejected = None

        def confirmed(self, cells, rotations, action):
            return tuple(action) != self.rejected

    model = Rejecting(task)
    first = greedy(task, model=model)
    assert first.solved
    model.rejected = tuple(first.actions[0])
    second = greedy(task, model=model)
    assert second.solved and tuple(second.actions[0]) != model.rejected
    assert rules.check_plan(task, second.actions).solved


def core_ring_task(name: str, ring, modules, goal):
    """A core at the origin with type-``s`` modules on the cells ``ring`` in start and goal, then
    the ``(type, cell)`` entries of ``modules`` and ``goal`` (types ``core``, ``a``, ``s``)."""
    def entries(extra):
        return ([{"type": "core", "pos": [0, 0, 0]}] + [{"type": "s", "pos": list(c)} for c in ring]
                + [{"type": t, "pos": list(c)} for t, c in extra])

    return parse_task({"format": "reconfig-task/1", "name": name, "bounds": 6,
                       "types": {"core": None, "a": None, "s": None}, "modules": entries(modules), "goal": entries(goal)})


def assert_every_move_confirmed(model, actions):
    here = model.start()
    for action in actions:
        assert model.confirmed(*here, action)
        here = model.apply(*here, action)


def confirmed_greedy_plan(task, model):
    """Greedy's plan of ``task`` under ``model``, checked: solved by the rules, every move confirmed."""
    plan = greedy(task, model=model)
    assert plan.solved and rules.check_plan(task, plan.actions).solved
    assert_every_move_confirmed(model, plan.actions)
    return plan


def closing_task():
    """Goal cell (1, 0, 0), for antenna-like type ``a``, has two free sides, (2, 0, 0) and
    (1, 0, -1); module 10 (type ``s``) belongs on (1, 0, -1), which leaves it one. Module 9
    (``a``, at (0, 2, 0)) belongs on (1, 0, 0); module 8 (``a``) stands on its goal cell
    (0, 0, 2)."""
    ring = [(0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (1, 1, 0), (1, -1, 0), (1, 0, 1)]
    return core_ring_task("closing", ring, [("a", (0, 0, 2)), ("a", (0, 2, 0)), ("s", (0, -2, 0))],
                          [("s", (1, 0, -1)), ("a", (0, 0, 2)), ("a", (1, 0, 0))])


class RejectingInto(MoveModel):
    """Moves whose ``confirmed`` fails: module 9 into (1, 0, 0) (as the handling failed module
    4 into (0, 2, 0) on heldout-n64 task 1); ``keeps_cells_open`` as for a large structure."""

    keeps_cells_open = True

    def confirmed(self, cells, rotations, action):
        return not (action[0] == 9 and self.decode(self.apply(cells, rotations, action)[0][9]) == (1, 0, 0))


def test_greedy_fills_a_goal_cell_before_a_move_closes_it():
    from reconfig.plan.greedy import _Greedy

    task = closing_task()
    model = RejectingInto(task)
    cells, rots = model.start()
    run = _Greedy(task, 6, 300, 0, 3, None, None, 32, 16, model)
    close = next(a for a, t, _q in model.successors(cells, rots) if a[0] == 10 and model.decode(t) == (1, 0, -1))
    fill = next(a for a, t, _q in model.successors(cells, rots) if a[0] == 9 and model.decode(t) == (1, 0, 0))
    assert [model.decode(y) for y in run.closing(cells, rots, close)] == [(1, 0, 0)]
    assert run.closing(cells, rots, fill) == []
    # the openings of (1, 0, 0): module 9's move, then its exchange with module 8
    value = run.h.value(model.key(cells, rots))
    openings = list(run.openings(cells, rots, value, run.closing(cells, rots, close)))
    assert openings[0] == (fill,) and [a[0] for a in openings[1]] == [8, 9]
    # without keeps_cells_open greedy closes the cell and takes the rejected move last; with it
    # greedy fills the cell first by the exchange, and no move it takes is rejected
    model.keeps_cells_open = False
    assert [a[0] for a in greedy(task, model=model).actions] == [10, 9]
    model.keeps_cells_open = True
    plan = confirmed_greedy_plan(task, model)
    assert [a[0] for a in plan.actions] == [8, 9, 10]
    # plain greedy (no confirmed check) is unchanged: the assignment's move first
    assert [a[0] for a in greedy(task).actions] == [9, 10]


def test_a_move_that_takes_the_last_free_side_of_a_goal_cell_closes_it():
    # goal cell (1, 0, 0), for type a, has one free side from the start, (2, 0, 0); module 11
    # (type s) moving there (onto the -y face of (2, 1, 0)) takes it: closing names the cell
    # (heldout-n64 task 3: (-2, 0, -1)); a move away from it does not
    from reconfig.plan.greedy import _Greedy

    ring = [(0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1), (2, 1, 0)]
    task = core_ring_task("last-side", ring, [("a", (0, 2, 0)), ("s", (0, -2, 0))], [("s", (2, 0, 0)), ("a", (1, 0, 0))])
    model = MoveModel(task)
    cells, rots = model.start()
    run = _Greedy(task, 6, 300, 0, 3, None, None, 32, 16, model)
    into = lambda m, cell: next(a for a, t, _q in model.successors(cells, rots)  # noqa: E731
                                if a[0] == m and model.decode(t) == cell)
    assert [model.decode(y) for y in run.closing(cells, rots, into(11, (2, 0, 0)))] == [(1, 0, 0)]
    assert run.closing(cells, rots, into(11, (3, 1, 0))) == []


def test_arm_aware_model_plans_direct_moves_only_on_large_structures():
    # up to CONFIRM_DIRECT_ABOVE modules a move StateReach keeps directly is confirmed as it is;
    # above, by the handling's transfer planning (handling.plans), and greedy keeps cells open
    task = line_task(5)
    state = rules.State.of(task)
    model = feasibility.ArmAwareModel(task)
    cells, rots = model.start()
    direct = [a for a in model.legal_actions(cells, rots) if model.state_reach(cells, rots).feasible(a)]
    assert direct and all(model.confirmed(cells, rots, a) for a in direct) and not model.keeps_cells_open
    model = feasibility.ArmAwareModel(task)
    model.CONFIRM_DIRECT_ABOVE = 4
    assert model.keeps_cells_open and not feasibility.ArmAwareModel(task, confirm=False).keeps_cells_open
    assert [model.confirmed(cells, rots, a) for a in direct] == [handling.plans(task, state, a) for a in direct]
    assert feasibility.ArmAwareModel.CONFIRM_DIRECT_ABOVE == 16


def test_arm_aware_model_drops_a_move_no_relay_gets_through():
    # on a line of 9 the far end cannot go next to the near end in one transfer nor by one relay:
    # the model drops it and the handling (one relay) fails it
    task = line_task(9)
    state = rules.State.of(task)
    model = feasibility.ArmAwareModel(task)
    cells, rots = model.start()
    far = (8, 0, 2, 0)
    assert rules.broken_rule(task, state, far) is None
    assert not model.state_reach(cells, rots).feasible(far) and not model.relayed(cells, rots, far)
    assert not [item for item in model.successors(cells, rots) if item[0] == far]
    with pytest.raises(collision.HandlingError, match="no relay works"):
        handling.handle_move(task, state, far, handling.initial_arm(state), recorder.Recorder(0.05), 0, max_relays=1)


def test_arm_aware_model_keeps_exactly_the_masked_legal_moves_not_forbidden(scrambled):
    task, mask, legal = scrambled
    model = feasibility.ArmAwareModel(task, relays=False)
    plain = MoveModel(task)
    cells, rots = model.start()
    kept = {(a[0], c) for a, c, _q in model.successors(cells, rots)}
    expected = {(a[0], plain.apply(cells, rots, a)[0][a[0]]) for a in plain.legal_actions(cells, rots)
                if mask[rules.flat_index(task, a)]}
    assert kept == expected and 0 < len(kept) < len({(a[0], c) for a, c, _ in plain.successors(cells, rots)})
    # with relays (the default) also the moves one relay of the handling's gets through
    relaying = feasibility.ArmAwareModel(task)
    relayed = {(a[0], plain.apply(cells, rots, a)[0][a[0]]) for a in plain.legal_actions(cells, rots)
               if not mask[rules.flat_index(task, a)] and relaying.relayed(cells, rots, a)}
    assert relayed and {(a[0], c) for a, c, _q in relaying.successors(cells, rots)} == expected | relayed
    action, cell, rot = next(iter(model.successors(cells, rots)))
    key = model.key(cells, rots)
    child = model.key(*model.apply(cells, rots, action))
    forbidding = feasibility.ArmAwareModel(task, {(key, child)})
    assert (action[0], cell) not in {(a[0], c) for a, c, _q in forbidding.successors(cells, rots)}
    i = action[0]
    module_out = feasibility.ArmAwareModel(task, {(key, model.element(i, cells[i], rots[i]))})
    left = {a[0] for a, _c, _q in module_out.successors(cells, rots)}
    assert i not in left and left == {a[0] for a, _c, _q in model.successors(cells, rots)} - {i}


def test_arm_aware_planners_plan_only_executable_moves():
    entry = generate.scrambled_task(4, 6, 4)
    lengths = {}
    for name in ("astar", "greedy"):
        result = planners.plan(entry.task, name, arm_aware=True)
        assert result.solved and result.extra["arm_aware"] and rules.check_plan(entry.task, result.actions).solved
        assert result.plan.extra["arm_aware"] and result.bound is None
        lengths[name] = len(result.actions)
    motion = handling.execute_plan(entry.task, result.actions)
    assert all(r["executable"] for r in motion.report)
    assert len(planners.plan(entry.task, "astar").actions) <= lengths["astar"]


def test_replanning_replaces_an_unexecutable_move_and_reaches_the_goal(tmp_path, capsys):
    # one move, the optimum, that no single foothold can do: without relays the handling stops,
    # with replanning it flies an arm-aware plan around and ends in the goal
    task = line_task(10)
    move = (9, 0, 2, 0)
    assert planners.plan(task, "astar").actions == (move,)
    stopped = handling.execute_plan(task, [move], max_relays=0)
    assert not stopped.report[0]["executable"]
    arm_replan = planners.arm_replanner(planners.search_of("astar"), relays=False)  # as the handling: no relays
    asked = []

    def replan(here, forbidden):
        asked.append(set(forbidden))
        return arm_replan(here, forbidden)

    motion = handling.execute_plan(task, [move], max_relays=0, replan=replan)
    state = rules.State.of(task)
    model = MoveModel(task)
    assert asked == [{handling.move_edge(model, state, move), handling.move_site(model, state, move)}]
    events = replans(motion)
    assert len(events) == 1 and events[0]["action"] == list(move) and events[0]["replaced"] == [list(move)]
    assert events[0]["by"] and all(r["executable"] for r in motion.report)
    done = executed_actions(motion)
    assert [list(a) for a in done] == events[0]["by"] and len(done) > 1
    assert rules.check_plan(task, done).solved
    end = rules.State.of(task)
    for a in done:
        end = rules.apply(task, end, a)
    np.testing.assert_array_equal(motion.positions[-1], end.positions)
    # the CLI: the motion file records the replan, the executed moves pass reconfig check
    save_task(task, tmp_path / "t.json")
    save_plan(Plan(task.name, "astar", (move,)), tmp_path / "p.json")
    args = ["handle", str(tmp_path / "t.json"), str(tmp_path / "p.json"), "--out", str(tmp_path / "m.npz"),
            "--max-relays", "0", "--executed", str(tmp_path / "e.json")]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "replanned at move" in out and "goal reached" in out and "1 replans" in out
    assert replans(load_motion(tmp_path / "m.npz"))[0]["by"] == events[0]["by"]
    assert main(["check", str(tmp_path / "t.json"), str(tmp_path / "e.json")]) == 0
    assert main(args[:-2] + ["--replan", "none"]) == 1


def test_a_failed_move_stays_forbidden_while_the_cells_around_its_ends_are_the_same():
    # the entry execute_plan adds for a failed move (move_site): the replanner does not choose the
    # same move (module identity, target) again after a module away from its ends moved, and may
    # once a cell next to either end changed
    task = generate.scrambled_task(0, 12, 6).task
    state = rules.State.of(task)
    model = feasibility.ArmAwareModel(task, relays=False)
    cells, rots = model.start()
    kept = [a for a, _c, _q in model.successors(cells, rots)]

    def keeps(forbidden, here, action):
        m = feasibility.ArmAwareModel(dataclasses.replace(task, positions=here.positions, rotations=here.rotations),
                                      forbidden, relays=False)
        c, r = m.start()
        return (action[0], m.apply(c, r, action)[0][action[0]]) in {(a[0], t) for a, t, _q in m.successors(c, r)}

    for failed in kept:
        site = handling.move_site(model, state, failed)
        after = {}
        for other in kept:
            here = rules.apply(task, state, other)
            if other[0] != failed[0] and rules.broken_rule(task, here, failed) is None and keeps(set(), here, failed):
                after.setdefault(handling.move_site(model, here, failed) == site, here)
        if len(after) == 2:
            break
    assert len(after) == 2
    assert not keeps({site}, state, failed)
    assert not keeps({site}, after[True], failed)  # a module moved away from the move's ends
    assert keeps({site}, after[False], failed)  # a cell next to an end changed
    assert not keeps({(site[0], None)}, after[False], failed)  # failed at two sites: anywhere
    assert keeps({handling.move_edge(model, state, failed)}, after[True], failed)  # the old rule: one state


def line_task_off_goal(n: int):
    """``line_task``, the far end's goal cell (0, 1, 0): (-1, 0, 0) is no goal cell."""
    task = line_task(n)
    return dataclasses.replace(task, goal=task.goal[:-1] + (dataclasses.replace(task.goal[-1], pos=(0, 1, 0)),))


def asked_after_two_failures(task, move):
    """The forbidden sets ``execute_plan`` asks its replanner for after ``move`` fails from the
    start twice: the first replan gives ``move`` again, every later one no plan."""
    asked = []

    def replan(here, forbidden):
        asked.append(set(forbidden))
        again = len(asked) == 1
        return PlanResult("again", here.name, "solved" if again else "stuck", (move,) if again else (), 0, 0.0, None, 0)

    handling.execute_plan(task, [move], max_relays=0, replan=replan)
    return asked


def test_two_failed_moves_into_one_cell_forbid_the_cell_to_their_type():
    # execute_plan: after the second failed move into one cell (no goal cell of the type) the
    # replanner is asked without any move of that module type into it; where it finds no plan,
    # without the entries that hold everywhere (the move's own sites kept), then without sites
    task = line_task_off_goal(10)
    move = (9, 0, 2, 0)  # no single foothold: fails at once without relays
    asked = asked_after_two_failures(task, move)
    state = rules.State.of(task)
    entry = handling.target_cell(MoveModel(task), state, move)
    site = handling.move_site(MoveModel(task), state, move)
    assert handling.is_site(entry) and [entry in f for f in asked] == [False, True, False, False]
    assert [site in f for f in asked] == [True, True, True, False]
    # the model drops every move of that type into that cell, and only those
    task = generate.scrambled_task(0, 12, 6).task
    state = rules.State.of(task)
    model = feasibility.ArmAwareModel(task, relays=False)
    cells, rots = model.start()
    kept = {(a[0], c) for a, c, _q in model.successors(cells, rots)}
    failed = next(iter(model.successors(cells, rots)))[0]
    entry = handling.target_cell(model, state, failed)
    _kind, type_id, cell = entry[0]
    closed = {(i, c) for i, c in kept if model.type_ids[i] == type_id and c == cell}
    forbidding = feasibility.ArmAwareModel(task, {entry}, relays=False)
    assert closed and {(a[0], c) for a, c, _q in forbidding.successors(cells, rots)} == kept - closed


def test_two_failed_moves_into_a_goal_cell_of_their_type_keep_the_cell_open():
    # heldout-n64 task 11: module 4 (solar) failed into (0, 0, -1), which the goal needs a solar
    # in; forbidding the type there left no plan, and the fallback without any site entry let
    # greedy offer the move again after one other module's move, four times. The cell stays
    # open, the failed move is forbidden from every structure, and the first set asked is kept
    task = line_task(10)
    move = (9, 0, 2, 0)
    asked = asked_after_two_failures(task, move)
    model, state = MoveModel(task), rules.State.of(task)
    entry = handling.target_cell(model, state, move)
    site = handling.move_site(model, state, move)
    assert handling.needed_by_goal(model, task, entry)
    assert not any(entry in f for f in asked) and (site[0], None) in asked[1]
    assert [site in f for f in asked] == [True, True, True, False]
    # the model keeps no move of 9 from here, and after 9 moved elsewhere its move into the cell
    forbidding = feasibility.ArmAwareModel(task, asked[1], relays=False)
    cells, rots = forbidding.start()
    y = entry[0][2]
    assert not any(a[0] == move[0] for a, _c, _q in forbidding.candidates(cells, rots))
    away = next(a for a, c, _q in feasibility.ArmAwareModel(task, relays=False).candidates(cells, rots) if c != y)
    cells, rots = forbidding.apply(cells, rots, away)
    assert any(a[0] == move[0] and c == y for a, c, _q in forbidding.candidates(cells, rots))


def test_env_arm_mask_option_from_the_config():
    from train import config as train_config
    from train.data import make_env

    config = train_config.load(None, ["env.arm_mask=true", "env.suite=experiments/suites/heldout-n8.json"])
    assert make_env(config).arm_mask_fn is not None  # the training env of ``reconfig train`` has it
    env = feasibility.with_arm_mask(make_env(config), config.env.arm_mask)
    assert env.arm_mask_fn is not None
    assert feasibility.with_arm_mask(env.replace(arm_mask_fn=None), False).arm_mask_fn is None


@pytest.mark.parametrize("seed, n, depth, roll", [(0, 12, 6, False), (1, 5, 3, True)])
def test_state_reach_equals_the_jax_mask_at_every_action(seed, n, depth, roll):
    task = generate.scrambled_task(seed, n, depth, roll_actions=roll).task
    n_rolls = 4 if roll else 1
    mask = np.asarray(MASK(task.positions, task.rotations, n_rolls)).reshape(n, n, 6, n_rolls)
    reach = feasibility.StateReach(task.positions, task.rotations)
    got = np.array([reach.feasible(a) for a in np.ndindex(mask.shape)]).reshape(mask.shape)
    np.testing.assert_array_equal(got, mask)
    assert 0 < mask.sum() < mask.size


class EagerArmAwareModel(feasibility.ArmAwareModel):
    """The arm-aware model without lazy checks: the search sees ``successors`` (the JAX mask)."""

    resolve = None


@pytest.mark.parametrize("seed, n, depth, roll", [(4, 6, 4, False), (0, 12, 6, False), (3, 5, 3, True)])
def test_lazy_arm_aware_search_equals_the_eager_one(seed, n, depth, roll):
    # same plan, same expansions and pushes, with and without forbidden moves
    from reconfig.plan.search import astar

    task = generate.scrambled_task(seed, n, depth, roll_actions=roll).task
    model = feasibility.ArmAwareModel(task)
    cells, rots = model.start()
    first = next(iter(model.successors(cells, rots)))
    edge = (model.key(cells, rots), model.key(*model.apply(cells, rots, first[0])))
    for forbidden in (frozenset(), {edge}):
        lazy = astar(task, model=feasibility.ArmAwareModel(task, forbidden))
        eager = astar(task, model=EagerArmAwareModel(task, forbidden))
        assert lazy.solved and (lazy.actions, lazy.nodes, lazy.generated) == (eager.actions, eager.nodes, eager.generated)
    assert lazy.actions[0] != first[0]


class RejectingFromPlusX(MoveModel):
    """``keeps_cells_open`` as for a large structure; ``confirmed`` fails a move into (1, 0, 0)
    while (2, 0, 0) is empty (as if the arm could not come in from +x)."""

    keeps_cells_open = True

    def confirmed(self, cells, rotations, action):
        after = self.apply(cells, rotations, action)[0]
        return not (self.decode(after[action[0]]) == (1, 0, 0) and self.encode((2, 0, 0)) not in after)


def test_greedy_opens_fills_and_closes_a_sealed_goal_cell():
    # goal cell (1, 0, 0), for type a, has every side taken from the start (heldout-n64 task 8:
    # next to the core); module 11 (a, at (0, 2, 0)) belongs there. unsealings: a neighbour
    # moves out, 11 moves in, the neighbour moves back; greedy takes the first one confirmed
    from reconfig.plan.greedy import _Greedy

    ring = [(0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1),
            (2, 0, 0), (2, 1, 0)]
    task = core_ring_task("sealed", ring, [("a", (0, 2, 0))], [("a", (1, 0, 0))])
    model = RejectingFromPlusX(task)
    cells, rots = model.start()
    run = _Greedy(task, 6, 300, 0, 3, None, None, 32, 16, model)
    assert [model.decode(y) for y in run.sealed(cells)] == [(1, 0, 0)]
    paths = list(run.unsealings(cells, rots, 1, run.sealed(cells)))
    assert paths and all(len(p) == 3 and p[0][0] == p[2][0] != 11 and p[1][0] == 11 for p in paths)
    assert len({p[0][0] for p in paths[:3]}) == 3  # the neighbours take turns
    plan = greedy(task, model=model)
    assert plan.solved and rules.check_plan(task, plan.actions).solved and len(plan.actions) == 3
    assert_every_move_confirmed(model, plan.actions)
    # without keeps_cells_open no unsealing is offered: the lookahead opens the +x side, which
    # confirmed fails
    model.keeps_cells_open = False
    first = greedy(task, model=model)
    assert first.solved and not model.confirmed(*model.apply(cells, rots, first.actions[0]), first.actions[1])


def flanked_task():
    """Module 9 (type a) on (1, 0, 0), an s goal cell next to the core with one free side, its
    goal (0, 2, 0); module 10 (type s) on (0, -2, 0), its goal the cell 9 leaves."""
    ring = [(0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1)]
    return core_ring_task("flanked", ring, [("a", (1, 0, 0)), ("s", (0, -2, 0))], [("s", (1, 0, 0)), ("a", (0, 2, 0))])


class RejectingWhileFlanked(MoveModel):
    """``keeps_cells_open`` as for a large structure; ``confirmed`` fails every move of module 9
    while (1, 1, 0) is taken (as if the arm needed that side of it free to grasp it)."""

    keeps_cells_open = True

    def confirmed(self, cells, rotations, action):
        return not (action[0] == 9 and self.encode((1, 1, 0)) in cells)


def test_greedy_frees_a_module_whose_moves_are_rejected():
    # module 9 (a) stands on (1, 0, 0), an s goal cell next to the core with one free side; its
    # moves are rejected while (1, 1, 0) is taken: freeings move that neighbour out, 9 to its goal
    # cell (0, 2, 0), the neighbour back (heldout-n64 task 10's module 11)
    from reconfig.plan.greedy import _Greedy

    task = flanked_task()
    model = RejectingWhileFlanked(task)
    cells, rots = model.start()
    run = _Greedy(task, 6, 300, 0, 3, None, None, 32, 16, model)
    value = run.h.value(model.key(cells, rots))
    paths = list(run.freeings(cells, rots, value, [9]))
    assert paths and all(len(p) == 3 and p[0][0] == p[2][0] and p[1][0] == 9 for p in paths)
    flank = next(p for p in paths if model.decode(cells[p[0][0]]) == (1, 1, 0))
    assert model.decode(model.apply(*model.apply(cells, rots, flank[0]), flank[1])[0][9]) == (0, 2, 0)
    confirmed_greedy_plan(task, model)
    # without keeps_cells_open greedy takes the rejected move
    model.keeps_cells_open = False
    first = greedy(task, model=model)
    assert first.solved and not model.confirmed(cells, rots, first.actions[0])


class RejectingUntilMoved(RejectingWhileFlanked):
    """``RejectingWhileFlanked``, and every move of module 9 also fails while (-1, 0, 0) is
    taken (as if the arm needed a foothold that module 10 leaves)."""

    def confirmed(self, cells, rotations, action):
        return super().confirmed(cells, rotations, action) and not (action[0] == 9 and self.encode((-1, 0, 0)) in cells)


def test_greedy_asks_a_freeing_again_after_the_structure_changed():
    # module 9 (a) on (1, 0, 0), an s goal cell with one free side: at the start its three moves
    # and every freeing fail (10 on (-1, 0, 0)); after 10 and 11 moved to their goal cells the
    # freeing passes and greedy takes it, not 9's rejected move (heldout-n64 task 10: module 11's
    # freeing failed before module 60's move and passed after it)
    ring = [(0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1), (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1)]
    task = core_ring_task("freed-later", ring, [("a", (1, 0, 0)), ("a", (-1, 0, 0)), ("a", (-1, 1, 0)), ("s", (0, -2, 0))],
                          [("s", (1, 0, 0)), ("a", (0, 2, 0)), ("a", (0, 0, 2)), ("a", (0, 0, -2))])
    model = RejectingUntilMoved(task)
    plan = confirmed_greedy_plan(task, model)
    assert [a[0] for a in plan.actions[:2]] == [10, 11] and len(plan.actions) == 6


def test_a_forbidden_target_cell_does_not_exclude_a_freeing_s_middle_move():
    # replanning forbade every move of type a into (0, 2, 0) (handling.target_cell); the freeings
    # of module 9 still move it there after its neighbour moved out, direct moves do not
    from reconfig.plan.greedy import _Greedy, _move_into

    task = flanked_task()
    plain = feasibility.ArmAwareModel(task)
    y = plain.encode((0, 2, 0))
    model = feasibility.ArmAwareModel(task, {(("cell", int(plain.type_ids[9]), y), None)})
    cells, rots = model.start()
    assert _move_into(plain, cells, rots, 9, y) is not None and _move_into(model, cells, rots, 9, y) is None
    run = _Greedy(task, 6, 300, 0, 3, None, None, 32, 16, model)
    paths = list(run.freeings(cells, rots, run.h.value(model.key(cells, rots)), [9]))
    assert paths and all(p[1][0] == 9 and model.apply(*model.apply(cells, rots, p[0]), p[1])[0][9] == y for p in paths)


class RejectingWhileFlankedAfterMoved(RejectingWhileFlanked):
    """``RejectingWhileFlanked``, and no move of module 9 at all while module 10 stands on
    (0, -2, 0) (as if replanning had forbidden them there)."""

    def moves(self, cells, wanted=None):
        held = cells[10] == self.encode((0, -2, 0))
        return (m for m in super().moves(cells, wanted) if not (held and m[0] == 9))


def test_greedy_frees_a_module_after_the_confirmed_moves_of_a_lookahead_path():
    # no one-move option lowers h (module 9's moves are not generated while 10 is on its start
    # cell): the lookahead moves 10 first, then 9 into (0, 2, 0), which is rejected (flanked);
    # freeing 9 after 10's move passes, and the path keeps 10's move first (heldout-n64 task 10's
    # replan from move 35: module 60's move, then module 11's freeing); then 10 goes into
    # (1, 0, 0), the cell 9 left
    task = flanked_task()
    model = RejectingWhileFlankedAfterMoved(task)
    plan = confirmed_greedy_plan(task, model)
    assert plan.actions[0][0] == 10 and [a[0] for a in plan.actions].count(9) == 1


class RejectingIntoTheLeftCell(RejectingWhileFlankedAfterMoved):
    """``RejectingWhileFlankedAfterMoved``, and module 10's moves into (1, 0, 0) fail while
    (1, 1, 0) is taken too."""

    def confirmed(self, cells, rotations, action):
        into = action[0] == 10 and self.decode(self.apply(cells, rotations, action)[0][10]) == (1, 0, 0)
        return super().confirmed(cells, rotations, action) and not (into and self.encode((1, 1, 0)) in cells)


def test_greedy_unseals_the_enclosed_cell_a_rejected_move_goes_into():
    # as above, but 10's move into the cell 9 left (one free side) is rejected too: (1, 1, 0)'s
    # module moves out, 10 in, back (_Greedy.reliefs), passing through the state the freeing
    # went through (heldout-n64 task 10: module 2 out and back around 11, then around 60)
    task = flanked_task()
    model = RejectingIntoTheLeftCell(task)
    confirmed_greedy_plan(task, model)


class RejectingWhileHeld(RejectingWhileFlanked):
    """``RejectingWhileFlanked``, and every move of module 9 also fails while module 10 stands
    on (0, -2, 0) (as if the arm's foothold needed it gone): at the start 9's one move and every
    freeing of 9 are rejected."""

    def confirmed(self, cells, rotations, action):
        return super().confirmed(cells, rotations, action) and not (action[0] == 9 and cells[10] == self.encode((0, -2, 0)))


def test_greedy_s_lookahead_skips_the_state_a_rejected_move_leads_to():
    # module 9's move into (0, 2, 0) is the only one that lowers h, and it is rejected, its
    # freeings too; the lookahead, not offering that move again, moves 10 out of the way first,
    # after which 9's freeing passes, then 10 goes into the cell 9 left (heldout-n64 task 10's
    # first plan: the lookahead offered module 11's rejected move three times, and greedy took it)
    task = flanked_task()
    model = RejectingWhileHeld(task)
    plan = confirmed_greedy_plan(task, model)
    assert plan.actions[0][0] == 10 and [a[0] for a in plan.actions].count(9) == 1


def test_an_arm_replanner_s_searches_share_the_handling_s_verdicts(monkeypatch):
    # planners.arm_replanner's models share one feasibility.ArmVerdicts: a replan's later tries
    # and later replans take handling.plans' verdicts of the moves asked before and ask each
    # move once (heldout-n64 task 13: a replan after move 18 asks greedy's moves from the first
    # plan's states again); the plans are those of models that ask everything anew
    monkeypatch.setattr(feasibility.ArmAwareModel, "CONFIRM_DIRECT_ABOVE", 0)  # every committed move asked
    task = generate.scrambled_task(1, 6, 4).task
    asked = []
    real = handling.plans

    def plans(task_, state, action, scenes=None):
        asked.append((state.positions.tobytes(), state.rotations.tobytes(), tuple(action)))
        return real(task_, state, action, scenes)

    monkeypatch.setattr(handling, "plans", plans)
    replan = planners.arm_replanner(planners.search_of("greedy"))
    first = replan(task)
    n = len(asked)
    assert first.solved and n > 0
    forbidden = {handling.move_edge(MoveModel(task), rules.State.of(task), first.actions[0])}
    tries = [replan(task), replan(task, forbidden)]
    state = rules.apply(task, rules.State.of(task), first.actions[0])
    here = dataclasses.replace(task, positions=state.positions.copy(), rotations=state.rotations.copy())
    later = replan(here)
    assert len(asked) == len(set(asked))  # each move asked once over the four searches
    fresh = [greedy(task, model=feasibility.ArmAwareModel(task)),
             greedy(task, model=feasibility.ArmAwareModel(task, forbidden)),
             greedy(here, model=feasibility.ArmAwareModel(here))]
    assert len(asked) > len(set(asked))  # new models ask again
    for kept, anew in zip([first] + tries + [later], fresh[:1] + fresh[:2] + fresh[2:]):
        assert kept.status == anew.status and kept.actions == anew.actions
    assert tries[0].actions == first.actions and tries[1].actions != first.actions
    verdicts = feasibility.ArmVerdicts()
    verdicts.bind(task).plans["x"] = True
    assert verdicts.bind(here).plans == {"x": True}  # a replan's task: another start only
    assert verdicts.bind(line_task(6)).plans == {}


def test_relays_take_one_move_model_per_task():
    # handling.relay_actions asks the legal cells of every relayed move of the task's MoveModel,
    # kept per task (its neighbour codes and memo fill as it is used), not a new one per call
    task = line_task(9)
    model = handling.move_model(task)
    assert handling.move_model(task) is model and isinstance(model, MoveModel)
    other = line_task(9)
    assert handling.move_model(other) is not model and handling.move_model(task) is model
    state = rules.State.of(task)
    before = len(model.neighbours)
    path, reach = handling.relays(task, state, (8, 0, 2, 0))
    assert path + reach and len(model.neighbours) > before


class MaskEverywhere(feasibility.ArmAwareModel):
    """``ArmAwareModel`` as it was: ``successors`` checks every move by the state's JAX mask."""

    def successors(self, cells, rotations, wanted=None):
        mask = self.arm_mask(cells, rotations)
        for item in self.candidates(cells, rotations, wanted):
            item = self._resolve(cells, rotations, item, lambda a: bool(mask[a]))
            if item is not None:
                yield item


@pytest.mark.parametrize("seed, n, depth, roll", [(1, 6, 4, False), (0, 12, 6, False), (3, 5, 3, True)])
def test_greedy_checks_the_moves_it_wants_by_state_reach_without_the_whole_mask(seed, n, depth, roll):
    # greedy asks successors of the moves that may lower h only: ArmAwareModel checks them one at
    # a time (StateReach), computing no JAX mask; same plans, expansions and moves generated
    task = generate.scrambled_task(seed, n, depth, roll_actions=roll).task
    model = feasibility.ArmAwareModel(task)
    lazy, eager = greedy(task, model=model), greedy(task, model=MaskEverywhere(task))
    assert lazy.solved and (lazy.actions, lazy.nodes, lazy.generated) == (eager.actions, eager.nodes, eager.generated)
    assert not model.verdicts.masks
    cells, rots = model.start()
    assert list(model.successors(cells, rots)) == list(MaskEverywhere(task).successors(cells, rots))
    assert model.verdicts.masks  # every move wanted: the mask


def _task13_states():
    """heldout-n64 task 13 and the distinct states of tests/arm/data/plans_verdicts_n64_task13.json,
    and those after 0, 10, 20 and 30 moves of greedy_n64_task13_first40.json."""
    import json
    from pathlib import Path

    from reconfig.core.task import load_suite

    here = Path(__file__).parent / "data"
    data = json.loads((here / "plans_verdicts_n64_task13.json").read_text())
    task = load_suite(f"experiments/suites/{data['suite']}.json")[1][data["task"]].task
    states = {(tuple(map(tuple, m["positions"])), tuple(m["rotations"])) for m in data["moves"]}
    state = rules.State.of(task)
    for step, action in enumerate(json.loads((here / "greedy_n64_task13_first40.json").read_text())["actions"]):
        if step % 10 == 0:
            states.add((tuple(map(tuple, state.positions.tolist())), tuple(state.rotations.tolist())))
        state = rules.apply(task, state, action)
    return task, sorted(states)


@pytest.mark.slow
def test_state_reach_equals_the_jax_mask_at_every_action_on_heldout_n64_states():
    # what lets greedy's successors use StateReach at N = 64: equal to the mask at all 24,576
    # actions of each of task 13's recorded states
    task, states = _task13_states()
    assert len(states) >= 6
    for positions, rotations in states:
        mask = np.asarray(MASK(np.array(positions), np.array(rotations), 1)).reshape(64, 64, 6, 1)
        reach = feasibility.StateReach(np.array(positions), np.array(rotations))
        got = np.array([reach.feasible(a) for a in np.ndindex(mask.shape)]).reshape(mask.shape)
        np.testing.assert_array_equal(got, mask)
        assert 0 < mask.sum() < mask.size
