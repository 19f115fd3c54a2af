"""Engine overhead: ticking a compiled btuf tree vs the same tree built by hand in py_trees.

The tree is the guided structure (Algorithm 4) with N leaves: N/2 goal conditions in F0
that fail and are re-checked every tick (the reactive part, where py_trees spends its
time) and N/2 actions in S1 that each run for a few ticks. Both sides use the same
leaf classes (the built-in null world's FactHolds, Wait, Idler) and step the same null
world once per tick; btuf's side runs the real engine with status tracking and trace
recording on. Reported: the median of the ratios btuf / by hand over 7 back-to-back repetitions.

btuf guards each leaf by giving it its own ``tick`` generator (exceptions become
FAILURE); that generator skips py_trees' per-tick debug-logger call, so a compiled
tree ticks *faster* than the hand-built one. The second row isolates the engine's
loop and status tracking: the hand-built tree, py_trees' own leaf ticks, ticked by
btuf's engine.

Goal: within 1.10x for 10, 1,000 and 10,000 leaves.

End to end (only when the btuf-pybullet plugin is installed): headless
pick-inspect-place episodes (the thesis's phase-2 tree, scene ``pick_place``, seeds
0, 1 and 2) run by btuf's engine, against

(a) the baseline, a raw PyBullet loop over the same bodies that replays the same
    motor commands: one untimed, recorded run of each episode logs every call that
    changes the simulated world's state (pybullet's ``setJointMotorControl*``,
    ``reset*``, ``change*``, ``applyExternal*`` and constraint calls on the physics
    client; in practice only the skills' ``setJointMotorControlArray`` targets,
    gains and forces) with the physics step it preceded. The baseline resets the
    world to the same scene and seed and, step by step, issues those calls and
    ``stepSimulation``: no tree, no IK, no guards, no contact reads, the same number
    of physics steps. It ends in exactly the episode's state (checked: cube pose and
    every joint's position and speed, compared exactly), so it simulates the same
    motion with the same contacts. A resting world stepped as often (the earlier
    baseline) is cheaper physics and is shown in the detail only. Goal 1.25x.
(b) the same tree built by hand in py_trees with the same skills and
    ``world.step()`` (the plugin's own loop): btuf's engine overhead end to end.

Each seed's episode runs 5 times, each time right beside its baselines; a ratio is
the median of those back-to-back pairs over all seeds, which holds up on a machine
whose speed drifts (physics cost varies between seeds: how many contact points the
fingers make on the cube differs). The times shown are the fastest run per seed,
summed over the seeds. World loading is excluded from every timing.

``python bench/run.py engine`` or ``python bench/bench_engine.py``.
"""

from __future__ import annotations

import sys
import statistics
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

GOAL = 1.10
SIZES = (10, 1_000, 10_000)
REPEATS = 7


def action_ticks(n: int) -> int:
    """Each action runs this long, so the tree is still busy when the timed ticks end."""
    return max(2, 2 * ticks_for(n) // (n - max(1, n // 2)))


def document(n: int):
    from btuf_cli.document.model import Node, Tree, validate

    half = max(1, n // 2)
    conditions = [Node(f"c{i}", "condition", "FactHolds", params={"fact": f"f{i}"}) for i in range(half)]
    actions = [Node(f"a{i}", "action", "Wait", params={"ticks": action_ticks(n)}) for i in range(n - half)]
    nodes = [
        Node("R0", "fallback", "root", ("S0", "I0"), role="root"),
        Node("S0", "sequence", "behaviour", ("F0", "I1"), role="behaviour"),
        Node("F0", "fallback", "goal", (*[c.id for c in conditions], "S1"), role="goal"),
        Node("S1", "sequence", "actions", tuple(a.id for a in actions), role="actions"),
        Node("I1", "action", "Idler", role="idle"),
        Node("I0", "action", "Idler", role="reset"),
        *conditions,
        *actions,
    ]
    return validate(Tree("bench", "guided", "R0", {x.id: x for x in nodes}))


def by_hand(n: int, world):
    """The same tree, written directly against py_trees."""
    import py_trees

    from btuf_cli.plugins.builtin_behaviours import FactHolds, Idler, Wait

    half = max(1, n // 2)
    conditions = [FactHolds(world, f"f{i}") for i in range(half)]
    actions = [Wait(world, action_ticks(n)) for _ in range(n - half)]
    s1 = py_trees.composites.Sequence("S1", memory=True, children=actions)
    f0 = py_trees.composites.Selector("F0", memory=False, children=[*conditions, s1])
    s0 = py_trees.composites.Sequence("S0", memory=True, children=[f0, Idler(world)])
    reset = py_trees.decorators.SuccessIsFailure("I0", Idler(world))
    return py_trees.composites.Selector("R0", memory=True, children=[s0, reset])


def ticks_for(n: int) -> int:
    return max(30, min(3000, 400_000 // n))


def time_by_hand(n: int, ticks: int) -> float:
    import py_trees

    from btuf_cli.plugins.builtin_behaviours import NullWorld

    world = NullWorld()
    world.reset(None, 0)
    root = by_hand(n, world)
    start = time.perf_counter()
    for _ in range(ticks):
        root.tick_once()
        if root.status != py_trees.common.Status.RUNNING:
            break
        world.step()
    elapsed = time.perf_counter() - start
    root.stop(py_trees.common.Status.INVALID)
    return elapsed


def time_btuf(n: int, ticks: int, registry, plan) -> tuple[float, int]:
    from btuf_cli.running import compile as compiler
    from btuf_cli.running import engine
    from btuf_cli.plugins.builtin_behaviours import NullWorld

    world = NullWorld()
    world.reset(None, 0)
    compiled = compiler.build(plan, world)
    tracker = engine.Tracker()
    start = time.perf_counter()
    result = engine.run(compiled, world, max_ticks=ticks, timeout=None, tracker=tracker)
    elapsed = time.perf_counter() - start
    assert result.ticks == ticks, result
    return elapsed, len(tracker.changes)


def time_tracking_only(n: int, ticks: int) -> float:
    """The engine's loop and status tracking on the hand-built tree (py_trees' own leaf ticks)."""
    from btuf_cli.running import engine
    from btuf_cli.plugins.builtin_behaviours import NullWorld
    from btuf_cli.running.compile import Compiled

    world = NullWorld()
    world.reset(None, 0)
    root = by_hand(n, world)
    compiled = Compiled(document(10), root, {}, {}, None, set(), set(), [root.children[0]], [], [], set())
    start = time.perf_counter()
    result = engine.run(compiled, world, max_ticks=ticks, timeout=None, tracker=engine.Tracker())
    elapsed = time.perf_counter() - start
    assert result.ticks == ticks, result
    return elapsed


PICK_INSPECT_PLACE = ("FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper",
                      "LiftObjectFromTableWithArm", "InspectObjectWhileLiftedFromTable", "PlaceObjectOnTable")
E2E_GOAL = 1.25
E2E_SEEDS = (0, 1, 2)
E2E_REPEATS = 5
# Every pybullet call that changes the simulated world's state without stepping it: what a
# recorded episode sent (in practice only the skills' motor commands), replayed by the baseline.
INPUTS = ("setJointMotorControl2", "setJointMotorControlArray", "setJointMotorControlMultiDof",
          "setJointMotorControlMultiDofArray", "resetJointState", "resetJointStatesMultiDof",
          "resetBasePositionAndOrientation", "resetBaseVelocity", "changeDynamics", "changeConstraint",
          "createConstraint", "removeConstraint", "applyExternalForce", "applyExternalTorque")


def pick_inspect_place():
    from btuf_cli.document import edits

    tree = edits.new_guided("pick-inspect-place")
    tree, _ = edits.add_leaf(tree, "condition", "ObjectPlacedOnTable")
    for skill in PICK_INSPECT_PLACE:
        tree, _ = edits.add_leaf(tree, "action", skill)
    return tree


def world_state(world) -> tuple:
    """Everything that moves, exactly: the cube's pose and every robot joint's position and speed."""
    import pybullet as p

    c = world.client
    joints = p.getJointStates(world.robot.body, range(p.getNumJoints(world.robot.body, physicsClientId=c)),
                              physicsClientId=c)
    return (p.getBasePositionAndOrientation(world.object, physicsClientId=c), tuple(s[:2] for s in joints))


def record(world, run_episode):
    """Run one episode with every state-changing call on the simulated world recorded.

    Returns the schedule, one list of (function, args, kwargs) per physics step, to be
    issued before that step, plus the episode's result and final state. Only calls on
    the physics client count (the plugin's IK twin is a second client).
    """
    import pybullet as p

    calls, originals = [], {}

    def wrap(fn):
        def recorded(*args, **kwargs):
            if kwargs.get("physicsClientId", 0) == world.client:
                calls.append((world.steps, fn, args, kwargs))
            return fn(*args, **kwargs)
        return recorded

    for name in INPUTS:
        if hasattr(p, name):
            originals[name] = getattr(p, name)
            setattr(p, name, wrap(originals[name]))
    try:
        result = run_episode()
    finally:
        for name, fn in originals.items():
            setattr(p, name, fn)
    schedule = [[] for _ in range(world.steps)]
    for step, fn, args, kwargs in calls:
        if step < len(schedule):  # a call after the last step (holding still at the end) steps nothing
            schedule[step].append((fn, args, kwargs))
    return schedule, result, world_state(world), len(calls)


def replay(world, schedule) -> float:
    """The baseline: a raw loop over the same bodies, replaying the recorded commands per step."""
    import pybullet as p

    step, c = p.stepSimulation, world.client
    start = time.perf_counter()
    for calls in schedule:
        for fn, args, kwargs in calls:
            fn(*args, **kwargs)
        step(physicsClientId=c)
    return time.perf_counter() - start


def end_to_end() -> list[dict]:
    try:
        import pybullet as p
        from btuf_pybullet import conditions, skills
        from btuf_pybullet.world import World
    except ImportError:
        print("bench_engine: btuf-pybullet is not installed; end-to-end benchmark skipped", file=sys.stderr)
        return []
    import py_trees

    from btuf_cli.running import compile as compiler
    from btuf_cli.running import engine
    from btuf_cli.plugins.registry import load_registry

    registry = load_registry(no_plugins=False)
    scene = registry.entries["scenes"]["pick_place"][0].path
    plan = compiler.plan(pick_inspect_place(), registry, "pybullet")
    world = World(gui=False)

    def btuf_episode():
        compiled = compiler.build(plan, world)
        start = time.perf_counter()
        result = engine.run(compiled, world, tracker=engine.Tracker())
        return time.perf_counter() - start, result

    def by_hand():
        leaves = [getattr(skills, name)(world) for name in PICK_INSPECT_PLACE]
        actions = py_trees.composites.Sequence("actions", memory=True, children=leaves)
        goal = py_trees.composites.Selector("goal", memory=False,
                                            children=[conditions.ObjectPlacedOnTable(world), actions])
        behaviour = py_trees.composites.Sequence("behaviour", memory=True, children=[goal, skills.Idler(world)])
        reset = py_trees.decorators.SuccessIsFailure("reset", skills.Idler(world))
        root = py_trees.composites.Selector("root", memory=True, children=[behaviour, reset])
        start = time.perf_counter()
        for _ in range(100_000):
            root.tick_once()
            if root.status != py_trees.common.Status.RUNNING:
                break
            world.step()
        return time.perf_counter() - start

    totals = {"btuf": 0.0, "replay": 0.0, "hand": 0.0, "rest": 0.0}
    ratios: dict[str, list[float]] = {"replay": [], "hand": []}  # btuf's time over each, run back to back
    steps = ticks = commands = 0
    exact = True
    try:
        for seed in E2E_SEEDS:
            world.reset(scene, seed)
            schedule, (_, result), final, n = record(world, btuf_episode)
            assert result.result == "SUCCESS", (seed, result)
            steps, ticks, commands = steps + len(schedule), ticks + result.ticks, commands + n
            best = {k: float("inf") for k in totals}
            for _ in range(E2E_REPEATS):
                world.reset(scene, seed)
                elapsed, again = btuf_episode()
                best["btuf"] = min(best["btuf"], elapsed)
                assert (again.ticks, world.steps) == (result.ticks, len(schedule)), "the episode is not deterministic"

                world.reset(scene, seed)
                replayed = replay(world, schedule)
                best["replay"] = min(best["replay"], replayed)
                ratios["replay"].append(elapsed / replayed)
                exact = exact and world_state(world) == final

                world.reset(scene, seed)
                hand_made = by_hand()
                best["hand"] = min(best["hand"], hand_made)
                ratios["hand"].append(elapsed / hand_made)
                assert world.steps == len(schedule), (world.steps, len(schedule))

                world.reset(scene, seed)  # the old baseline: the same number of steps of a resting world
                start = time.perf_counter()
                for _ in range(len(schedule)):
                    p.stepSimulation(physicsClientId=world.client)
                best["rest"] = min(best["rest"], time.perf_counter() - start)
            for k in totals:
                totals[k] += best[k]
    finally:
        world.close()
    mine, base, hand, rest = totals["btuf"], totals["replay"], totals["hand"], totals["rest"]
    seeds = f"seeds {E2E_SEEDS[0]}-{E2E_SEEDS[-1]}" if len(E2E_SEEDS) > 1 else f"seed {E2E_SEEDS[0]}"
    return [
        {
            "name": "pick-inspect-place episodes vs a raw PyBullet loop replaying their motor commands",
            "ratio": statistics.median(ratios["replay"]),
            "goal": E2E_GOAL,
            "detail": (f"{seeds}, {ticks} ticks, {steps} physics steps: btuf {mine:.3f} s, raw replay "
                       f"{base:.3f} s ({commands} recorded commands; replay "
                       f"{'reproduces the episodes exactly' if exact else 'DIVERGED from the episodes'}); "
                       f"btuf's overhead {(mine - base) * 1e3:.0f} ms = {(mine - base) / steps * 1e6:.1f} us/step; "
                       f"a resting world steps {steps} times in {rest:.3f} s; the ratio is the median of "
                       f"{len(ratios['replay'])} back-to-back pairs, "
                       f"{min(ratios['replay']):.2f}-{max(ratios['replay']):.2f}"),
        },
        {
            "name": "pick-inspect-place episodes vs the same tree by hand in py_trees",
            "ratio": statistics.median(ratios["hand"]),
            "goal": GOAL,
            "detail": f"btuf {mine:.3f} s, by hand (same skills, world.step) {hand:.3f} s (sums of the fastest "
                      f"runs per seed; the ratio is the median of {len(ratios['hand'])} back-to-back pairs, "
                      f"{min(ratios['hand']):.2f}-{max(ratios['hand']):.2f})",
        },
    ]


def run() -> list[dict]:
    from btuf_cli.running import compile as compiler
    from btuf_cli.plugins.registry import load_registry

    registry = load_registry(no_plugins=True)
    results = []
    for n in SIZES:
        ticks = ticks_for(n)
        plan = compiler.plan(document(n), registry, "null")
        hand, ours, tracking = [], [], []
        changes = 0
        time_by_hand(n, ticks)  # warm up
        time_btuf(n, ticks, registry, plan)
        for _ in range(REPEATS):
            hand.append(time_by_hand(n, ticks))
            elapsed, changes = time_btuf(n, ticks, registry, plan)
            ours.append(elapsed)
            tracking.append(time_tracking_only(n, ticks))
        base, mine, track = min(hand), min(ours), min(tracking)
        # each repetition runs the three back to back: the median of their ratios holds up
        # on a machine whose speed drifts; the times shown are the fastest of each
        results.append({
            "name": f"engine overhead, {n} leaves",
            "ratio": statistics.median(o / h for o, h in zip(ours, hand)),
            "goal": GOAL,
            "detail": (f"{ticks} ticks: by hand {base * 1e3:.1f} ms ({base / ticks * 1e6:.1f} us/tick), "
                       f"btuf {mine * 1e3:.1f} ms, {changes} status changes traced"),
        })
        results.append({
            "name": f"engine loop + status tracking alone, {n} leaves",
            "ratio": statistics.median(t / h for t, h in zip(tracking, hand)),
            "goal": GOAL,
            "detail": f"the hand-built tree ticked by btuf's engine: {track * 1e3:.1f} ms",
        })
    return results + end_to_end()


if __name__ == "__main__":
    for item in run():
        print(f"{item['name']}: {item['ratio']:.3f}x (goal <= {item['goal']}x)  {item['detail']}")
