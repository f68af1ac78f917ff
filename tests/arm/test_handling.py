"""Executing plans with the walking arm: every move executed or reported, limits, physics of
grasp and release, walking frames, relays, the CLI."""

import numpy as np
import pytest

from reconfig.arm import collision, constants, geometry, handling, recorder, surface, walking
from reconfig.arm import kinematics as kin
from reconfig.arm.motion import PHASES, load_motion, save_motion
from reconfig.cli import main
from reconfig.core import generate, lattice, rules
from reconfig.core.task import Plan, parse_task, save_plan, save_task

DT = 0.05


@pytest.fixture(scope="module")
def executed():
    out = []
    for seed, rolls in ((0, False), (1, False), (5, True)):
        entry = generate.scrambled_task(seed, 8, 4, roll_actions=rolls)
        out.append((entry, handling.execute_plan(entry.task, entry.reference_plan, dt=DT)))
    return out


def tool_world(motion, s):
    return motion.foothold_frames[motion.foothold[s]] @ kin.forward_kinematics(motion.q[s])


def test_every_move_is_executed_or_reported_with_a_reason(executed):
    for entry, motion in executed:
        assert [r["move"] for r in motion.report] == list(range(len(entry.reference_plan)))
        for r in motion.report:
            assert r["executable"] or r["reason"]
            if r["executable"]:
                assert r["footholds"] and r["duration"] > 0 and r["path_length"] > 0
    assert executed[2][0].task.roll_actions and any(a[3] for a in executed[2][0].reference_plan)
    # these small tasks are all executable
    assert all(r["executable"] for _e, m in executed for r in m.report)


def test_no_joint_limit_and_no_speed_limit_is_exceeded(executed):
    for _entry, motion in executed:
        assert kin.within_limits(motion.q).all()
        same_base = motion.foothold[1:] == motion.foothold[:-1]
        speed = np.abs(np.diff(motion.q, axis=0))[same_base] / motion.dt
        assert np.all(speed <= kin.MAX_JOINT_SPEED + 1e-6)


def test_walking_swaps_ends_where_the_tool_latched(executed):
    swaps = 0
    for _entry, motion in executed:
        for s in np.flatnonzero(motion.foothold[1:] != motion.foothold[:-1]):
            before, after = s, s + 1
            np.testing.assert_allclose(motion.q[after], motion.q[before][::-1], atol=1e-12)
            new_base = motion.foothold_frames[motion.foothold[after]]
            np.testing.assert_allclose(tool_world(motion, before), new_base @ kin.rot_x_pi(), atol=1e-6)
            swaps += 1
    assert swaps > 0


def test_carried_module_leaves_its_cell_and_lands_in_the_target(executed):
    for _entry, motion in executed:
        grasps = [e for e in motion.events if e["kind"] == "grasp"]
        releases = [e for e in motion.events if e["kind"] == "release"]
        assert len(grasps) == len(releases) >= len(motion.report)
        for g, r in zip(grasps, releases):
            move, i = g["move"], g["module"]
            assert r["module"] == i and r["move"] == move
            s_grasp, s_release = g["sample"], r["sample"]
            assert np.all(motion.carried[s_grasp:s_release] == i)
            assert motion.carried[s_release] == -1
            start = geometry.module_pose(motion.positions[move][i], motion.rotations[move][i])
            if g is not grasps[0] and grasps[grasps.index(g) - 1]["move"] == move:
                prev = releases[grasps.index(g) - 1]  # regrasp after a relay
                start = geometry.module_pose(prev["cell"], motion.rotations[move][i])
            grip = np.linalg.inv(tool_world(motion, s_grasp)) @ start
            placed = tool_world(motion, s_release - 1) @ grip
            np.testing.assert_allclose(placed[:3, 3], r["cell"], atol=1e-6)
            if r["cell"] == motion.positions[move + 1][i].tolist():  # rolled as the move says
                np.testing.assert_allclose(placed[:3, :3], lattice.ROTATIONS[motion.rotations[move + 1][i]], atol=1e-6)
        for r in motion.report:
            last = [e for e in releases if e["move"] == r["move"]][-1]
            assert last["cell"] == motion.positions[r["move"] + 1][r["action"][0]].tolist()


def test_carried_module_never_enters_the_structure(executed):
    # independent of the separating-axis test: points inside the carried cube stay out of every
    # other module's cell (allowing the 1e-3 of contact)
    grid = np.stack(np.meshgrid(*[np.linspace(-0.45, 0.45, 4)] * 3), -1).reshape(-1, 3)
    for _entry, motion in executed:
        grasps = [e for e in motion.events if e["kind"] == "grasp"]
        first_grasp = {}
        for e in grasps:
            first_grasp.setdefault(e["move"], e["sample"])
        for s in np.flatnonzero(motion.carried >= 0)[::3]:
            move, i = motion.move[s], motion.carried[s]
            g = max(e["sample"] for e in grasps if e["sample"] <= s)
            if g != first_grasp[move]:
                continue  # after a relay the module starts from its relay cell
            start = geometry.module_pose(motion.positions[move][i], motion.rotations[move][i])
            pose = tool_world(motion, s) @ np.linalg.inv(tool_world(motion, g)) @ start
            points = grid @ pose[:3, :3].T + pose[:3, 3]
            others = np.delete(motion.positions[move], i, axis=0)
            inside = np.max(np.abs(points[:, None, :] - others[None, :, :]), axis=2) < 0.5 - 1e-3
            assert not inside.any(), f"sample {s}: module {i} overlaps the structure"


def test_motion_round_trips_and_phases_are_valid(executed, tmp_path):
    _entry, motion = executed[0]
    save_motion(motion, tmp_path / "m.npz")
    back = load_motion(tmp_path / "m.npz")
    for name in ("q", "foothold", "footholds", "foothold_frames", "carried", "move", "phase", "positions"):
        np.testing.assert_array_equal(getattr(back, name), getattr(motion, name))
    assert back.events == motion.events and back.report == motion.report
    assert set(np.unique(motion.phase)) <= set(range(len(PHASES)))
    assert {"walk", "approach", "grasp", "retreat", "carry", "dock", "release"} <= {PHASES[p] for p in motion.phase}


def line_task(n=10):
    data = {
        "format": "reconfig-task/1", "name": f"line-{n}", "bounds": 12,
        "types": {"core": None, "structure": None},
        "modules": [{"type": "core" if m == 0 else "structure", "pos": [m, 0, 0]} for m in range(n)],
        "goal": [{"type": "core", "pos": [0, 0, 0]}]
        + [{"type": "structure", "pos": [m, 0, 0]} for m in range(1, n - 1)]
        + [{"type": "structure", "pos": [-1, 0, 0]}],
    }
    return parse_task(data), (n - 1, 0, 2, 0)


def test_far_move_needs_a_relay_and_is_reported_without_one():
    task, move = line_task()
    direct = handling.execute_plan(task, [move], dt=DT, max_relays=0)
    report = direct.report[0]
    assert not report["executable"] and report["reason"].startswith("no single foothold")
    assert [e["kind"] for e in direct.events] == ["unexecutable"]
    relayed = handling.execute_plan(task, [move], dt=DT)
    report = relayed.report[0]
    assert report["executable"] and report["relays"] >= 1 and report["walking_steps"] > 0
    assert "relay" in [e["kind"] for e in relayed.events]
    assert "relay" in {PHASES[p] for p in relayed.phase}
    assert kin.within_limits(relayed.q).all()


def test_moves_after_an_unexecutable_one_are_reported_not_attempted():
    task, move = line_task()
    motion = handling.execute_plan(task, [move, (8, 7, 4, 0)], dt=DT, max_relays=0)
    assert not motion.report[0]["executable"]
    assert motion.report[1]["reason"].startswith("not attempted")


def test_walk_reaches_the_far_end_of_a_line():
    task, _ = line_task(8)
    surf = surface.build_surface_map(task.positions, task.rotations)
    arm = handling.initial_arm(rules.State.of(task))
    goal = surface.face_id(7, 4)
    rec = recorder.Recorder(DT)
    arm, steps = walking.walk(arm, surf, task.positions.astype(float), goal, rec, 0)
    assert arm.face == goal and steps >= 2
    np.testing.assert_allclose(arm.frame, geometry.foothold_frame(surf, goal))
    assert len([e for e in rec.events if e["kind"] == "walk"]) == steps


def test_module_hits_separating_axis_cases():
    cells = np.array([[1.0, 0.0, 0.0]])
    pose = np.eye(4)
    assert not collision.module_hits(pose[None], cells)  # touching face to face
    pose[:3, 3] = [0.5, 0, 0]
    assert collision.module_hits(pose[None], cells)
    turned = np.eye(4)
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    turned[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    turned[:3, 3] = [-0.1, 0, 0]
    assert collision.module_hits(turned[None], cells)  # corner of the turned cube pokes in
    turned[:3, 3] = [-0.25, 0, 0]
    assert not collision.module_hits(turned[None], cells)


def test_handle_cli_writes_motion_and_reports_each_move(tmp_path, capsys):
    entry = generate.scrambled_task(3, 6, 2)
    save_task(entry.task, tmp_path / "t.json")
    save_plan(Plan(entry.task.name, "reference", entry.reference_plan), tmp_path / "p.json")
    assert main(["handle", str(tmp_path / "t.json"), str(tmp_path / "p.json"), "--out", str(tmp_path / "m.npz")]) == 0
    out = capsys.readouterr().out
    assert out.count("move ") == len(entry.reference_plan) and "moves executable" in out
    assert load_motion(tmp_path / "m.npz").task == entry.task.name
    assert main(["handle", str(tmp_path / "t.json"), str(tmp_path / "p.json"), "--out", str(tmp_path / "x.npz"),
                 "--dt", "0"]) == 2


def test_arm_hits_a_module_in_its_way_and_free_move_goes_around():
    base = np.eye(4)
    base[:3, 3] = [0.0, 0.0, 0.5]  # top face of a module at the origin
    straight = np.zeros((1, 5))
    assert not collision.arm_hits(base, straight, np.array([[0.0, 0.0, 0.0]]))
    assert collision.arm_hits(base, straight, np.array([[0.0, 0.0, 3.0]]))
    assert not collision.arm_hits(base, straight, np.array([[1.0, 0.0, 3.0]]))  # beside the link
    # turning J1 half a turn with the arm bent sweeps through a module beside it: the free move
    # stands the arm up, turns and bends down again
    q0 = np.array([0.0, 1.0, 0.6, 0.4, 0.0])
    q1 = np.array([np.pi, 1.0, 0.6, 0.4, 0.0])
    side = kin.joint_positions(q0 * [0, 1, 1, 1, 1] + [np.pi / 2, 0, 0, 0, 0])[3] + base[:3, 3]
    cells = np.array([[0.0, 0.0, 0.0], np.round(side)])
    assert collision.arm_hits(base, collision.interpolate(q0, q1), cells)
    samples = collision.free_move(base, q0, q1, cells, DT)
    np.testing.assert_allclose(samples[-1], q1)
    assert not collision.arm_hits(base, samples, cells)
    assert np.abs(samples[:, 1:4]).sum(axis=1).min() < 1e-9  # it stood straight up on the way


def test_arm_links_stay_out_of_the_structure(executed):
    # independent of arm_hits: joint frames by the chain of transforms, link points every 0.02,
    # the structure of the moment (the moved module at its old cell until its release)
    releases = {}
    for _entry, motion in executed:
        for e in motion.events:
            if e["kind"] == "release":
                releases.setdefault(e["move"], []).append(e["sample"])
        for s in range(0, motion.n_samples, 7):
            move = motion.move[s]
            if move < 0:
                continue
            done = bool(releases.get(move)) and s >= releases[move][-1]
            cells = motion.positions[move + 1 if done else move]
            if motion.carried[s] >= 0:
                cells = np.delete(cells, motion.carried[s], axis=0)
            elif not done and any(r <= s for r in releases.get(move, [])):
                continue  # between a relay put-down and the regrasp
            q = motion.q[s]
            frame = motion.foothold_frames[motion.foothold[s]] @ kin.rot_z(q[0]) @ kin.trans_z(kin.L1)
            for joint, length in zip((1, 2, 3), kin.LINKS[1:]):
                start = frame[:3, 3]
                frame = frame @ kin.rot_y(q[joint]) @ kin.trans_z(float(length))
                u = np.linspace(constants.ARM_RADIUS, length - constants.ARM_RADIUS, 80)[:, None] / length
                points = start + u * (frame[:3, 3] - start)
                gap = np.linalg.norm(np.maximum(np.abs(points[:, None] - cells[None]) - 0.5, 0), axis=2)
                assert gap.min() >= constants.ARM_RADIUS - constants.PENETRATION_TOL - 0.01, (s, joint)
        releases.clear()


@pytest.mark.parametrize("planner,seed", [("greedy", 40), ("greedy", 41), ("astar", 42)])
def test_plans_from_the_planners_are_executed_or_reported(planner, seed):
    from reconfig.commands import planners

    entry = generate.scrambled_task(seed, 8, 4)
    result = planners.plan(entry.task, planner)
    assert result.solved and result.actions
    motion = handling.execute_plan(entry.task, result.actions, dt=DT)
    assert len(motion.report) == len(result.actions)
    assert all(r["executable"] or r["reason"] for r in motion.report)
    assert kin.within_limits(motion.q).all()
    same_base = motion.foothold[1:] == motion.foothold[:-1]
    assert np.all(np.abs(np.diff(motion.q, axis=0))[same_base] / DT <= kin.MAX_JOINT_SPEED + 1e-6)


def test_relay_cells_within_reach_get_a_far_move_through_without_the_surface_path(monkeypatch):
    task, move = line_task()
    before = rules.State.of(task)
    surf_without = surface.build_surface_map(before.positions, before.rotations, removed=(move[0],))
    from reconfig.arm import transfer

    path, reach = handling.relay_actions(task, before, move, transfer.carry_waypoints(surf_without, before, *move[:3]),
                                          surf_without)
    assert path and reach  # both kinds exist on a line
    hops = surface.hop_distances(surf_without, surface.face_id(move[1], move[2]))
    ranks = [hops[surface.face_id(j, k)] for _, j, k, _ in reach]
    assert ranks == sorted(ranks)  # nearest the target face on the surface map first
    cells = lambda actions: {tuple(rules.target_cell(before, j, k)) for _, j, k, _ in actions}  # noqa: E731
    assert not cells(path) & cells(reach)
    monkeypatch.setattr(handling, "carry_waypoints", lambda *a: [])  # no relay on the surface path
    relayed = handling.execute_plan(task, [move], dt=DT)
    assert relayed.report[0]["executable"] and relayed.report[0]["relays"] >= 1
    monkeypatch.setattr(handling, "MAX_REACH_RELAYS", 0)
    stuck = handling.execute_plan(task, [move], dt=DT)
    assert "no relay works (0 on the surface path, 0 elsewhere in reach tried)" in stuck.report[0]["reason"]


def test_walk_steps_off_the_face_path_to_a_farther_foothold():
    # on this structure no face of the A* face path to face 16 can be latched at some point; the
    # walk steps to another face within reach, nearer the goal, and gets there from it
    task = generate.scrambled_task(0, 10, 6).task
    state = rules.State.of(task)
    surf = surface.build_surface_map(state.positions, state.rotations)
    arm = handling.initial_arm(state)
    cells = state.positions.astype(np.float64)
    with pytest.raises(collision.HandlingError, match="walking: no face of the path"):
        walking.walk(arm, surf, cells, 16, recorder.Recorder(0.05), 0, max_detours=0, breadth_first=False)
    rec = recorder.Recorder(0.05)
    end, steps = walking.walk(arm, surf, cells, 16, rec, 0)
    assert end.face == 16 and steps >= 2
    hops = [(e["from"], e["to"]) for e in rec.events if e["kind"] == "walk"]
    path = surface.shortest_path(surf, arm.face, 16)
    assert hops[0][0] == arm.face and hops[-1][1] == 16 and all(a[1] == b[0] for a, b in zip(hops, hops[1:]))
    assert any(to not in path for _frm, to in hops)  # a foothold off the first path
    q = np.array(rec.q)
    assert kin.within_limits(q).all()
    for frame_index in set(rec.foothold):  # the links stay out of the structure on every stretch
        on = np.array(rec.foothold) == frame_index
        assert not collision.arm_hits(rec.frames[frame_index], q[on], cells, self_check=False)


def test_a_cornered_arm_walks_out_by_breadth_first_search():
    # heldout-n16-paper's s20010 after its first arm-aware move: from where the arm stands (face
    # 90, joints as the dock left them) no face of the path to face 2 nor any detour face can be
    # latched; a breadth-first search over walking steps gets there in two steps (by face 74)
    positions = np.array([[0, 0, 0], [-1, 1, -2], [0, 1, -1], [1, 0, 0], [0, -4, 1], [1, -5, 1], [0, 1, -2],
                          [1, -2, 1], [1, 0, 1], [0, 0, -1], [-1, 1, -3], [1, 1, 1], [0, -1, 1], [1, -4, 1],
                          [1, -1, 1], [1, -3, 1]])
    rotations = np.array([0, 5, 9, 20, 13, 1, 5, 19, 13, 8, 5, 22, 19, 8, 17, 21])
    surf = surface.build_surface_map(positions, rotations)
    q = np.array([3.141592653589793, -0.3428368497663641, -1.303168512874698, -1.4955872909487313, 0.0])
    arm = recorder.ArmState(90, geometry.foothold_frame(surf, 90), q)
    cells = positions.astype(np.float64)
    with pytest.raises(collision.HandlingError, match="walking: no face of the path beyond face 90"):
        walking.walk(arm, surf, cells, 2, recorder.Recorder(DT), 0, breadth_first=False)
    rec = recorder.Recorder(DT)
    search = walking.StepSearch(arm, surf, cells, DT)
    end, steps = walking.walk(arm, surf, cells, 2, rec, 0, search=search)
    assert end.face == 2 and steps == 2
    np.testing.assert_allclose(end.frame, geometry.foothold_frame(surf, 2))
    hops = [(e["from"], e["to"]) for e in rec.events if e["kind"] == "walk"]
    assert hops == [(90, 74), (74, 2)]
    q_rec = np.array(rec.q)
    assert kin.within_limits(q_rec).all()
    for frame_index in set(rec.foothold):
        on = np.array(rec.foothold) == frame_index
        assert not collision.arm_hits(rec.frames[frame_index], q_rec[on], cells, self_check=False)
    tests = search.tests
    assert search.steps_to(2) is not None and search.tests == tests  # kept for the next goal


def test_relays_after_which_the_move_cannot_work_are_skipped_and_the_motion_is_the_same(monkeypatch):
    # on a line of 9 most relays leave the move illegal or out of reach (may_work): handle_move
    # does not try them; trying every relay (may_work always true) gives the same verdicts and samples
    task, far = line_task(9)
    state = rules.State.of(task)
    path, reach = handling.relays(task, state, far)
    skipped = [r for r in path + reach if not handling.may_work(task, rules.apply(task, state, r), far, 0)]
    assert skipped and len(skipped) < len(path + reach)

    def run(action, max_relays):
        rec = recorder.Recorder(DT)
        try:
            _arm, after, report = handling.handle_move(task, state, action, handling.initial_arm(state), rec, 0,
                                                       max_relays)
            verdict = (True, report.relays, tuple(after.positions.ravel()))
        except collision.HandlingError as err:
            verdict = (False, str(err))
        return verdict, np.array(rec.q), rec.events

    cases = [((8, 0, 1, 0), 1), (far, 1)]
    pruned = [run(*case) for case in cases]
    assert pruned[0][0][:2] == (True, 1) and not pruned[1][0][0]
    monkeypatch.setattr(handling, "may_work", lambda *args: True)
    for (verdict, q, events), case in zip(pruned, cases):
        everything = run(*case)
        assert everything[0] == verdict and everything[2] == events
        np.testing.assert_array_equal(everything[1], q)


def _task5_after_move0():
    """heldout-n64's s41100 after its first arm-aware greedy move (module 48 onto face 5 of 13)."""
    from reconfig.core.task import load_suite

    _suite, entries = load_suite("experiments/suites/heldout-n64.json")
    task = entries[4].task
    return task, rules.apply(task, rules.State.of(task), (48, 13, 5, 0))


def test_an_arm_left_in_a_pocket_strands_and_one_on_the_open_surface_does_not():
    # where the handling's first foothold (face 172) left the arm after that move, a breadth-first
    # search over walking steps reaches 9 faces of 214; from face 157 (also a foothold of the move)
    # it reaches more than MIN_WALKABLE_FACES
    from reconfig.arm import transfer

    task, after = _task5_after_move0()
    surf = surface.build_surface_map(after.positions, after.rotations)
    q = np.array([0.0, 0.33667392511244554, -1.9847391027079642, -1.4935274759942745, -3.141592653589793])
    pocket = recorder.ArmState(172, geometry.foothold_frame(surf, 172), q)
    assert transfer.strands(pocket, after, DT)
    assert not transfer.strands(recorder.ArmState(157, geometry.foothold_frame(surf, 157), np.zeros(5)), after, DT)


def test_with_every_foothold_stranding_the_transfer_takes_the_first_as_without_the_check(monkeypatch):
    # the check on (KEEP_WALKABLE_ABOVE 0) and no foothold of four modules can walk to
    # MIN_WALKABLE_FACES faces: the first that plans is taken, the motion the same as unchecked
    from reconfig.arm import transfer

    cells = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]]
    task = parse_task({
        "format": "reconfig-task/1", "name": "ell-4", "bounds": 4, "types": {"structure": None},
        "modules": [{"type": "structure", "pos": c} for c in cells],
        "goal": [{"type": "structure", "pos": c} for c in cells[:2] + [[1, 1, 0]] + cells[3:]],
    })
    move = (2, 1, 1, 0)  # the module at (2, 0, 0) onto the +y face of (1, 0, 0)
    unchecked = handling.execute_plan(task, [move], dt=DT)
    monkeypatch.setattr(transfer, "KEEP_WALKABLE_ABOVE", 0)
    monkeypatch.setattr(transfer, "MIN_WALKABLE_FACES", 1000)
    checked = handling.execute_plan(task, [move], dt=DT)
    assert checked.report[0]["executable"]
    drop = lambda reports: [{k: v for k, v in r.items() if k != "planning_time"} for r in reports]  # noqa: E731
    assert drop(checked.report) == drop(unchecked.report)
    np.testing.assert_array_equal(checked.q, unchecked.q)


def test_where_rising_at_fixed_rolls_hits_the_free_move_goes_by_the_rest_posture():
    # heldout-n64's s41102 after three moves and a relay of module 34 (onto face 1 of module 16):
    # the arm at face 215 as the relay's lift-off left it; standing straight up with its rolls as
    # they are hits the structure, the quintic to the rest posture (rolls turning) does not
    from reconfig.core.task import load_suite

    _suite, entries = load_suite("experiments/suites/heldout-n64.json")
    task = entries[6].task
    state = rules.State.of(task)
    for move in [(17, 6, 3, 0), (38, 1, 2, 0), (8, 3, 1, 0), (34, 16, 1, 0)]:
        state = rules.apply(task, state, move)
    surf = surface.build_surface_map(state.positions, state.rotations)
    cells = state.positions.astype(float)
    base = geometry.foothold_frame(surf, 215)
    q0 = np.array([3 * np.pi / 2, -0.590889395726121, -1.6620339669185566, -0.8886692909451153, np.pi / 2])
    up = q0 * [1, 0, 0, 0, 1]
    assert collision.arm_hits(base, collision.interpolate(q0, up), cells)
    assert not collision.arm_hits(base, collision.interpolate(q0, np.zeros(5)), cells)
    samples = collision.free_move(base, q0, up, cells, DT)
    np.testing.assert_allclose(samples[-1], up)
    assert not collision.arm_hits(base, samples, cells)
    assert np.abs(samples).sum(axis=1).min() < 1e-9  # by the rest posture


def test_above_16_modules_plans_asks_the_relay_s_own_transfer_too(monkeypatch):
    # heldout-n64 task 10 after its first 11 moves: module 11 onto face 0 of module 5 has no
    # direct transfer, and plans after its relay onto face 1 of module 5, which itself does not
    # plan; so the move only went through plans while the relay was taken on trust (the handling
    # failed it)
    from reconfig.arm import transfer
    from reconfig.core.task import load_suite

    task = load_suite("experiments/suites/heldout-n64.json")[1][9].task
    before = rules.State.of(task)
    for action in ([48, 28, 2, 0], [3, 8, 4, 0], [23, 26, 5, 0], [14, 0, 4, 0], [8, 0, 2, 0], [12, 3, 3, 0],
                   [58, 8, 3, 0], [1, 2, 4, 0], [4, 12, 0, 0], [9, 6, 5, 0], [13, 0, 0, 0]):
        before = rules.apply(task, before, tuple(action))
    move, relay = (11, 5, 0, 0), (11, 5, 1, 0)
    monkeypatch.setattr(handling, "relays", lambda *a: ([relay], []))  # that relay only
    [(_, mid)] = handling.kept_relays(task, before, move)
    assert not transfer.transfer_plans(task, before, move) and transfer.transfer_plans(task, mid, move)
    assert not handling.plans(task, before, move)
    monkeypatch.setattr(handling, "PLAN_RELAYS_ABOVE", 64)  # the relay on trust, as at N <= 16
    assert handling.plans(task, before, move)


@pytest.mark.slow
def test_plans_keeps_its_verdicts_on_heldout_n64_moves_whether_scenes_are_shared_or_not():
    # handling.plans' verdicts at 192737e, before its Scene sharing (transfer.Scenes), its kept
    # carry, dock and lift-off checks (Scene.kept) and the reach check of all footholds in one
    # IK batch: moves arm-aware greedy asked on heldout-n64 task 13 and legal moves sampled at
    # its states (tests/arm/data; 4 of 10 False, two of them moves of module 3 from one state).
    # All with one Scenes shared, as ArmAwareModel.confirmed asks them, and the second of those
    # two with a new one too (the first left its structure's Scene behind)
    import json
    from pathlib import Path

    from reconfig.arm import transfer
    from reconfig.core.task import load_suite

    data = json.loads((Path(__file__).parent / "data" / "plans_verdicts_n64_task13.json").read_text())
    task = load_suite(f"experiments/suites/{data['suite']}.json")[1][data["task"]].task
    moves = [(rules.State(np.array(m["positions"], dtype=np.int64), np.array(m["rotations"], dtype=np.int64)),
              tuple(m["action"]), m["plans"]) for m in data["moves"]]
    expected = [verdict for _s, _a, verdict in moves]
    assert True in expected and False in expected
    scenes = transfer.Scenes()
    assert [handling.plans(task, state, action, scenes) for state, action, _v in moves] == expected
    state, action, verdict = moves[-2]
    assert action == (3, 46, 2, 0) and handling.plans(task, state, action) == verdict
