"""Executing moves with the walking arm and whole plans (paper Section IV.B, Fig. 11).

A move is one transfer (``transfer``) when a single foothold reaches both ends; otherwise a
relay: the module is first put down on a free cell along the A* path (a legal move of its own;
then on other free cells within reach, nearest the target on the surface map), the arm walks (``walking``), regrasps and finishes. A plan runs move by move; where the arm
cannot execute a move, an optional replanner gives the rest of the plan from there.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from reconfig.arm import kinematics as kin
from reconfig.arm import surface
from reconfig.arm.collision import HandlingError, arm_hits
from reconfig.arm.geometry import foothold_frame
from reconfig.arm.motion import Motion
from reconfig.arm.reach import StateReach
from reconfig.arm.recorder import ArmState, MoveReport, Recorder
from reconfig.arm.transfer import Scene, Scenes, carry_waypoints, transfer_move, transfer_plans
from reconfig.core import rules
from reconfig.core.successors import MoveModel
from reconfig.core.task import Task

#: Relay cells tried beyond those of the surface path (each costs a search over footholds).
MAX_REACH_RELAYS = 6


def move_model(task: Task) -> MoveModel:
    """The ``MoveModel`` of ``task``, kept for the last ``_KEPT_MODELS`` tasks (by identity): its
    neighbour codes and immovable-module memo fill as it is used, and ``relay_actions`` asks it
    of every move it relays, from the same few structures."""
    entry = _MODELS.get(id(task))
    if entry is None or entry[0] is not task:
        if len(_MODELS) >= _KEPT_MODELS:
            del _MODELS[next(iter(_MODELS))]
        entry = _MODELS[id(task)] = (task, MoveModel(task))
    return entry[1]


_KEPT_MODELS = 8
_MODELS: dict[int, tuple[Task, MoveModel]] = {}


def relay_actions(task: Task, before: rules.State, action, carry_cells, surf_without) -> tuple[list, list]:
    """Legal moves that put module ``i`` down first: on a free cell of the A* face path, farthest
    first; then (at most ``MAX_REACH_RELAYS``) on other free cells within the arm's reach of its
    cell, nearest the target face on the surface map first."""
    i, j, k, _r = action
    n = task.n_modules
    model = move_model(task)
    codes = tuple(model.encode(p) for p in before.positions)
    # the cells i may move to: a move's legality depends on its target cell, not on its anchor
    legal = {model.decode(t) for _i, t, _anchors in model.moves(codes, lambda m: None if m == i else ())}
    targets = [[tuple(int(x) for x in rules.target_cell(before, j2, k2)) for k2 in range(6)] for j2 in range(n)]
    path = []
    for cell in reversed(carry_cells):
        cell = tuple(int(x) for x in cell)
        if cell in legal:
            path.append(next((i, j2, k2, 0) for j2 in range(n) for k2 in range(6)
                             if j2 != i and targets[j2][k2] == cell))
    seen = {targets[a[1]][a[2]] for a in path}
    seen.add(targets[j][k])
    goal = surface.face_id(j, k)
    hops = surface.hop_distances(surf_without, goal) if goal in surf_without.direction else {}
    reach = []
    for j2 in range(n):
        for k2 in range(6):
            cell = targets[j2][k2]
            if j2 == i or cell in seen or np.linalg.norm(np.subtract(cell, before.positions[i])) > kin.REACH:
                continue
            if cell in legal:
                seen.add(cell)
                reach.append((hops.get(surface.face_id(j2, k2), len(hops) + 1), cell, (i, j2, k2, 0)))
    return path, [a for *_, a in sorted(reach)[:MAX_REACH_RELAYS]]


def relays(task: Task, before: rules.State, action, surf_without=None) -> tuple[list, list]:
    """The relay moves ``handle_move`` tries for ``action`` from ``before``, in its order:
    ``relay_actions`` on the surface map without the module (``surf_without``, built if None)."""
    i, j, k, _r = action
    if surf_without is None:
        surf_without = surface.build_surface_map(before.positions, before.rotations, removed=(i,))
    return relay_actions(task, before, action, carry_waypoints(surf_without, before, i, j, k), surf_without)


def kept_relays(task: Task, before: rules.State, action, reach: StateReach | None = None, surf_without=None):
    """``(relay, structure after it)`` for the ``relays`` of ``action`` that ``reach``
    (``before``'s ``StateReach``, made if None) keeps and after which ``action`` is still legal,
    in order (``surf_without`` as in ``relays``). A relay moves only the module, so the structure
    without it (R5) is ``before``'s after every relay: found once."""
    reach = StateReach(before.positions, before.rotations) if reach is None else reach
    connected = None
    for relay in (r for side in relays(task, before, action, surf_without) for r in side):
        if reach.feasible(relay):
            mid = rules.apply(task, before, relay)
            if connected is None:
                connected = rules.connected_without(before, int(action[0]))
            if rules.broken_rule(task, mid, action, connected) is None:
                yield relay, mid


def may_work(task: Task, before: rules.State, action, max_relays: int) -> bool:
    """A necessary condition of ``handle_move`` with ``max_relays`` that plans no arm motion:
    ``StateReach`` keeps the move, or (``max_relays`` > 0) one of the ``kept_relays`` after
    which the move may work with one relay fewer. Where it fails, ``handle_move`` fails: each
    transfer it would try starts with the same ``StateReach`` check."""
    reach = StateReach(before.positions, before.rotations)
    if reach.feasible(action):
        return True
    return max_relays > 0 and any(may_work(task, mid, action, max_relays - 1)
                                  for _relay, mid in kept_relays(task, before, action, reach))


def plans(task: Task, before: rules.State, action, scenes: Scenes | None = None) -> bool:
    """Whether the handling's transfer planning gets ``action`` through from ``before``, wherever
    the arm stands: the move's transfer plans (``transfer.transfer_plans``: key poses, grasp and
    dock lines, carry, link collisions), or, after one of the ``relays`` that ``StateReach``
    keeps, the move's transfer plans there (legal and kept there) and, above
    ``PLAN_RELAYS_ABOVE`` modules, the relay's own transfer plans too. Closer to ``handle_move``
    than ``may_work`` and dearer (seconds a move at N = 64), so searches ask it of the moves they
    commit to (``feasibility.ArmAwareModel.confirmed``). Walks are not planned (nor, at most
    ``PLAN_RELAYS_ABOVE`` modules, the relay's own transfer), and two nested relays are not
    tried: the handling stays the judge. ``scenes``: the ``transfer.Scenes`` to take each
    structure's ``Scene`` from (kept by a caller that asks again from the same structures), or
    None for new ones; the move's and the relays' own transfers share ``before``'s."""
    scenes = Scenes() if scenes is None else scenes
    scene = scenes.of(before)
    if transfer_plans(task, before, action, scene):
        return True
    own = task.n_modules > PLAN_RELAYS_ABOVE
    return any(transfer_plans(task, mid, action, scenes.of(mid)) and (not own or transfer_plans(task, before, relay, scene))
               for relay, mid in kept_relays(task, before, action, scene.reach, scene.without(action[0])[0]))


#: Largest structure on which ``plans`` takes a relay's own transfer on trust (heldout-n64 task
#: 10, move 11: the move planned after 9 relays of module 11, none of which planned itself, and
#: the handling failed it).
PLAN_RELAYS_ABOVE = 16


def handle_move(task: Task, before: rules.State, action, arm: ArmState, rec: Recorder, move: int,
                max_relays: int = 2) -> tuple[ArmState, rules.State, MoveReport]:
    """Record the motion of one move (direct or relayed); HandlingError carries the reason. The
    direct transfer and the relays share one ``transfer.Scene``; a relay after which the move
    cannot work (``may_work``: illegal, or out of reach with the relays left) is not tried, as
    its transfer would lead nowhere."""
    action = tuple(int(x) for x in action)
    report = MoveReport(move, action, True)
    start = time.perf_counter()
    first = rec.n
    scene = Scene(before, arm, rec.dt)
    try:
        arm, after = transfer_move(task, before, action, arm, rec, move, report, scene=scene)
    except HandlingError as direct:
        if max_relays == 0:
            raise
        i = action[0]
        mark = rec.mark()
        path, reach = relays(task, before, action, scene.without(i)[0])
        for relay in path + reach:
            after_relay = rules.apply(task, before, relay)
            if rules.broken_rule(task, after_relay, action) is not None or \
                    not may_work(task, after_relay, action, max_relays - 1):
                continue
            try:
                saved = dataclasses.replace(report, footholds=list(report.footholds))
                arm1, mid = transfer_move(task, before, relay, arm, rec, move, report, "relay", scene)
                rec.event("relay", move, i, cell=[int(x) for x in mid.positions[i]])
                arm, after, sub = handle_move(task, mid, action, arm1, rec, move, max_relays - 1)
            except HandlingError:
                rec.rollback(mark)
                report = saved
                continue
            report.footholds += sub.footholds
            report.walking_steps += sub.walking_steps
            report.relays += 1 + sub.relays
            break
        else:
            raise HandlingError(f"{direct}; no relay works ({len(path)} on the surface path, "
                                f"{len(reach)} elsewhere in reach tried)") from None
    report.duration = (rec.n - first) * rec.dt
    report.path_length = _tool_path_length(rec, first)
    report.planning_time = time.perf_counter() - start
    return arm, after, report


def _tool_path_length(rec: Recorder, first: int) -> float:
    if rec.n - first < 2:
        return 0.0
    q = np.array(rec.q[first:])
    idx = np.array(rec.foothold[first:])
    frames = np.array(rec.frames)[idx]
    tips = (frames @ kin.forward_kinematics(q))[:, :3, 3]
    steps = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    return float(steps[idx[1:] == idx[:-1]].sum())


def initial_arm(state: rules.State) -> ArmState:
    """The arm at rest standing straight out of a free face, one of module 0's if its links
    are clear of the structure there (else the first such face of another module)."""
    surf = surface.build_surface_map(state.positions, state.rotations)
    cells = state.positions.astype(np.float64)
    faces = sorted(surf.nodes, key=lambda f: (surface.split_face_id(f)[0] != 0, f))
    for face in faces:
        arm = ArmState(face, foothold_frame(surf, face), np.zeros(5))
        if not arm_hits(arm.frame, arm.q[None], cells):
            return arm
    return ArmState(faces[0], foothold_frame(surf, faces[0]), np.zeros(5))


def move_edge(model: MoveModel, state: rules.State, action) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """A move as the pair of merged identities (``MoveModel.key``) before and after it: what
    replanning forbids once the arm could not execute the move."""
    cells = tuple(model.encode(p) for p in state.positions)
    rots = tuple(int(q) for q in state.rotations)
    return model.key(cells, rots), model.key(*model.apply(cells, rots, action))


def module_exit(model: MoveModel, state: rules.State, module: int) -> tuple[tuple[int, ...], int]:
    """Every move of ``module`` from ``state`` as one forbidden entry: the state's merged identity
    and the module's identity code (``MoveModel.element``); replanning forbids it once two moves
    of the module have failed there."""
    cells = tuple(model.encode(p) for p in state.positions)
    rots = tuple(int(q) for q in state.rotations)
    return model.key(cells, rots), model.element(module, cells[module], rots[module])


#: Distance (cells, on each axis) from a failed move's source and target within which the
#: structure must be unchanged for replanning to forbid the move again (``move_site``).
SITE_RADIUS = 1
_SITE_OFFSETS = [(dx, dy, dz) for dx in range(-SITE_RADIUS, SITE_RADIUS + 1)
                 for dy in range(-SITE_RADIUS, SITE_RADIUS + 1) for dz in range(-SITE_RADIUS, SITE_RADIUS + 1)]


def site_cells(model: MoveModel, cells, i: int, target: int) -> frozenset:
    """The cells (``MoveModel`` codes) within ``SITE_RADIUS`` on each axis of module ``i``'s
    cell or of cell ``target`` that the other modules of the state ``cells`` occupy."""
    occupied = set(cells)
    occupied.discard(cells[i])
    out = set()
    for centre in (cells[i], target):
        x, y, z = model.decode(centre)
        for dx, dy, dz in _SITE_OFFSETS:
            p = (x + dx, y + dy, z + dz)
            if max(abs(v) for v in p) <= model.bounds and model.encode(p) in occupied:
                out.add(model.encode(p))
    return frozenset(out)


def move_site(model: MoveModel, state: rules.State, action) -> tuple[tuple, frozenset]:
    """A failed move as a forbidden entry that outlives its structure: ``(("site", old, new),
    near)``, the moved module's identity codes (``MoveModel.element``: type, facing, cell) before
    and after, and its ``site_cells``. Replanning forbids a move with the same identity codes
    from every structure whose site cells are the same, whatever the rest of the structure;
    ``(("site", old, new), None)`` (``execute_plan``: once it has failed at two sites) from
    every structure."""
    cells = tuple(model.encode(p) for p in state.positions)
    rots = tuple(int(q) for q in state.rotations)
    i = action[0]
    cells_after, rots_after = model.apply(cells, rots, action)
    old, new = model.element(i, cells[i], rots[i]), model.element(i, cells_after[i], rots_after[i])
    return ("site", old, new), site_cells(model, cells, i, cells_after[i])


def target_cell(model: MoveModel, state: rules.State, action) -> tuple[tuple, None]:
    """A failed move's target cell as a forbidden entry: ``(("cell", type id, cell), None)``
    (``MoveModel`` code of the cell). Replanning forbids every move of a module of that type
    into that cell from every structure (``execute_plan``: once moves of that type have failed
    there twice)."""
    type_id, _, cell = model.split_element(move_site(model, state, action)[0][2])
    return ("cell", int(type_id), cell), None


def is_site(entry) -> bool:
    """Whether a forbidden entry outlives its structure: a ``move_site`` or a ``target_cell``."""
    return entry[0][:1] in (("site",), ("cell",))


def needed_by_goal(model: MoveModel, task: Task, entry) -> bool:
    """Whether the goal puts a module of a ``target_cell`` entry's type into its cell. Such an
    entry would leave the goal unreachable: no module of the type could fill the cell. On
    heldout-n64 task 11 (solar into (0, 0, -1)) every replan with it found no plan in its budget,
    and the fallback without site entries let greedy offer the failed move again after one other
    module's move, four times."""
    (_kind, type_id, cell), _none = entry
    pos = tuple(int(x) for x in model.decode(cell))
    name = task.type_names[type_id]
    return any(g.type == name and tuple(g.pos) == pos for g in task.goal)


def forbid_failed(model: MoveModel, task: Task, state: rules.State, action, forbidden: set, failures: dict) -> None:
    """Add to ``forbidden`` what the handling's failure of ``action`` from ``state`` forbids
    (``execute_plan``), counting failures in ``failures``: the ``move_edge``; the ``module_exit``
    after two failed moves of the module from the structure; the ``move_site``, and the site
    entry with None after two sites; the ``target_cell`` after two failed moves of the type into
    the cell, unless the goal needs the type there (``needed_by_goal``)."""
    edge = move_edge(model, state, action)
    forbidden.add(edge)
    failures[(edge[0], action[0])] = failures.get((edge[0], action[0]), 0) + 1
    if failures[(edge[0], action[0])] >= 2:  # the module itself is out of the arm's way here
        forbidden.add(module_exit(model, state, action[0]))
    site = move_site(model, state, action)
    forbidden.add(site)
    failures[site[0]] = failures.get(site[0], 0) + 1
    if failures[site[0]] >= 2:  # failed at two sites: the move itself is out of the arm's way
        forbidden.add((site[0], None))
    cell = target_cell(model, state, action)
    failures[cell] = failures.get(cell, 0) + 1
    if failures[cell] >= 2 and not needed_by_goal(model, task, cell):  # the cell is out of the way
        forbidden.add(cell)


def is_everywhere(entry) -> bool:
    """Whether a forbidden entry holds in every structure: a ``target_cell`` or a ``move_site``
    with site cells None."""
    return is_site(entry) and entry[1] is None


#: The names of ``named_relaxations``' sets, in order (recorded by the ``replan`` event's ``tries``).
RELAXATIONS = ("all", "no_everywhere", "no_sites")
#: The name of ``execute_plan``'s fallback try in the ``replan`` event's ``tries`` (every entry forbidden).
FALLBACK = "fallback"


def named_relaxations(forbidden: set) -> list[tuple[str, set]]:
    """The forbidden sets replanning tries in turn until one gives a plan, each with its name in
    ``RELAXATIONS``: ``forbidden`` ("all"); without the entries that hold in every structure
    (``is_everywhere``), so the failed moves stay forbidden at their sites ("no_everywhere");
    without any site entry, only the failed steps and module exits of their own structures
    ("no_sites"). Sets equal to the one before are left out."""
    out = [(RELAXATIONS[0], set(forbidden))]
    for name, keep in zip(RELAXATIONS[1:], (lambda e: not is_everywhere(e), lambda e: not is_site(e))):
        fewer = {e for e in forbidden if keep(e)}
        if fewer != out[-1][1]:
            out.append((name, fewer))
    return out


def execute_plan(task: Task, actions, dt: float = 0.05, max_relays: int = 2, progress=None,
                 replan=None, max_replans: int = 8, fallback=None) -> Motion:
    """Turn a legal plan into a Motion; moves run in order. When one cannot be executed it is
    reported to ``progress`` and recorded by an ``unexecutable`` event; then, without ``replan``,
    execution stops there and the rest is reported as not attempted. With ``replan(task_here,
    forbidden) -> PlanResult`` (a planner from the current structure: ``task_here`` starts
    there; ``forbidden`` holds the ``move_edge`` of every move found unexecutable so far), the
    new plan replaces the rest of the moves, a ``replan`` event records both, and execution goes
    on, at most ``max_replans`` times; after two failed moves of one module from one structure,
    every move of that module from there is forbidden (``module_exit``). A failed move is also
    forbidden from later structures with the same cells around its source and target
    (``move_site``): the arm needs a foothold and a way near both ends, which the rest of the
    structure changes less, so greedy would otherwise choose the same move again after moving a
    module elsewhere (a rule of thumb, as is forbidding a move whatever the arm's position: the
    handling stays the judge), and from every structure once it has failed at two sites; once
    two moves of modules of one type into one cell have failed, every move of that type into
    that cell is forbidden (``target_cell``: on heldout-n64 task 1, five of seven failures were
    moves into one cell, by two modules), unless the goal needs that type there
    (``needed_by_goal``); where the planner finds no plan with those entries, it plans again
    with fewer (``named_relaxations``: first without those that hold in every structure, then without
    any site entry); the event's ``tries`` lists each set asked (``named_relaxations``' name,
    its size, the planner's status, time and moves), ``status`` and ``planning_time`` are the
    last try's. Where no set gives a plan, ``fallback`` (same signature, None: none) is asked
    with every entry forbidden, a try named ``FALLBACK`` (``planners.arm_replanner`` without
    ``confirm``: the handling judges the moves it gives, as any). The bookkeeping is ``forbid_failed``. ``report`` and ``positions`` follow the executed moves (and, after a stop, the
    failed one and the rest)."""
    check = rules.check_plan(task, actions)
    if check.bad_step is not None:
        raise ValueError(f"the plan is not legal: {check.message}")
    state = rules.State.of(task)
    states = [state]
    arm = initial_arm(state)
    rec = Recorder(dt)
    rec.add(arm.q[None], "idle", arm, -1, -1)
    reports: list[dict] = []
    pending = [tuple(int(x) for x in a) for a in actions]
    model = MoveModel(task) if replan is not None else None
    forbidden: set = set()
    failures: dict = {}
    replans = 0
    while pending:
        s, a = len(reports), pending[0]
        mark = rec.mark()
        start = time.perf_counter()
        try:
            arm, after, report = handle_move(task, state, a, arm, rec, s, max_relays)
        except HandlingError as err:
            rec.rollback(mark)
            rec.event("unexecutable", s, a[0], reason=str(err))
            report = MoveReport(s, a, False, str(err), planning_time=time.perf_counter() - start)
            if progress is not None:
                progress(report)
            if replan is None or replans >= max_replans:
                break
            replans += 1
            forbid_failed(model, task, state, a, forbidden, failures)
            here = dataclasses.replace(task, positions=state.positions.copy(), rotations=state.rotations.copy())
            tries = []
            asks = [(name, allowed, replan) for name, allowed in named_relaxations(forbidden)]
            for name, allowed, planner in asks + ([] if fallback is None else [(FALLBACK, set(forbidden), fallback)]):
                result = planner(here, allowed)
                tries.append({"set": name, "forbidden": len(allowed), "status": result.status,
                              "planning_time": result.time_s, "moves": len(result.actions)})
                if result.solved:
                    break
            by = [list(x) for x in result.actions] if result.solved else None
            rec.event("replan", s, a[0], action=list(a), reason=str(err), replaced=[list(x) for x in pending],
                      by=by, status=result.status, planning_time=result.time_s, tries=tries)
            if by is None:
                break
            pending = [tuple(x) for x in by]
            continue
        reports.append(report.to_dict())
        if progress is not None:
            progress(report)
        pending.pop(0)
        state = after
        states.append(state)
    if pending:  # stopped at pending[0]
        reports.append(report.to_dict())
        for a in pending[1:]:
            reports.append(MoveReport(len(reports), a, False,
                                      f"not attempted: move {report.move} could not be executed").to_dict())
        for a in pending:
            states.append(rules.apply(task, states[-1], a))
    rec.add(arm.q[None], "idle", arm, -1, -1)
    q = np.array(rec.q)
    if not kin.within_limits(q).all():
        raise AssertionError("a joint limit is exceeded in the recorded motion")
    return Motion(
        dt=dt,
        q=q,
        foothold=np.array(rec.foothold, dtype=np.int32),
        footholds=np.array(rec.footholds, dtype=np.int32).reshape(-1, 2),
        foothold_frames=np.array(rec.frames).reshape(-1, 4, 4),
        carried=np.array(rec.carried, dtype=np.int32),
        move=np.array(rec.move, dtype=np.int32),
        phase=np.array(rec.phase, dtype=np.int8),
        positions=np.array([st.positions for st in states]),
        rotations=np.array([st.rotations for st in states]),
        events=rec.events,
        report=reports,
        task=task.name,
    )
