"""Engine overhead: ticking a compiled btuf tree vs the same tree built by hand in py_trees.

The tree is the guided structure (Algorithm 4) with N leaves: N/2 goal conditions in F0
that fail and are re-checked every tick (the reactive part, where py_trees spends its
time) and N/2 actions in S1 that each run for a few ticks. Both sides use the same
leaf classes (the built-in null world's FactHolds, Wait, Idler) and step the same null
world once per tick; btuf's side runs the real engine with status tracking and trace
recording on. Reported: best of several alternating repetitions, ratio btuf / by hand.

btuf guards each leaf by giving it its own ``tick`` generator (exceptions become
FAILURE); that generator skips py_trees' per-tick debug-logger call, so a compiled
tree ticks *faster* than the hand-built one. The second row isolates the engine's
loop and status tracking: the hand-built tree, py_trees' own leaf ticks, ticked by
btuf's engine.

Goal: within 1.10x for 10, 1,000 and 10,000 leaves.

End to end (only when the btuf-pybullet plugin is installed): one headless
pick-inspect-place episode (the thesis's phase-2 tree, scene ``pick_place``, seed 0)
run by btuf's engine, against (a) a raw PyBullet loop: the same world reset again
(same bodies) and ``stepSimulation`` called as many times as the episode stepped
physics; goal 1.25x; and (b) the same tree built by hand in py_trees with the same
skills and ``world.step()`` (the plugin's own loop): btuf's end-to-end overhead.
World loading is excluded from every timing (the same for all three).

``python bench/run.py engine`` or ``python bench/bench_engine.py``.
"""

from __future__ import annotations

import sys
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
    from btuf_cli.model import Node, Tree, validate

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

    from btuf_cli.builtin_behaviours import FactHolds, Idler, Wait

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

    from btuf_cli.builtin_behaviours import NullWorld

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
    from btuf_cli import compile as compiler
    from btuf_cli import engine
    from btuf_cli.builtin_behaviours import NullWorld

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
    from btuf_cli import engine
    from btuf_cli.builtin_behaviours import NullWorld
    from btuf_cli.compile import Compiled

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
E2E_REPEATS = 5


def pick_inspect_place():
    from btuf_cli import edits

    tree = edits.new_guided("pick-inspect-place")
    tree, _ = edits.add_leaf(tree, "condition", "ObjectPlacedOnTable")
    for skill in PICK_INSPECT_PLACE:
        tree, _ = edits.add_leaf(tree, "action", skill)
    return tree


def end_to_end() -> list[dict]:
    try:
        import pybullet as p
        from btuf_pybullet import conditions, skills
        from btuf_pybullet.world import World
    except ImportError:
        print("bench_engine: btuf-pybullet is not installed; end-to-end benchmark skipped", file=sys.stderr)
        return []
    import py_trees

    from btuf_cli import compile as compiler
    from btuf_cli import engine
    from btuf_cli.plugins import load_registry

    registry = load_registry(no_plugins=False)
    scene = registry.entries["scenes"]["pick_place"][0].path
    plan = compiler.plan(pick_inspect_place(), registry, "pybullet")
    world = World(gui=False)
    ours, raw, hand = [], [], []
    steps = ticks = 0
    try:
        for _ in range(E2E_REPEATS):
            world.reset(scene, 0)
            compiled = compiler.build(plan, world)
            start = time.perf_counter()
            result = engine.run(compiled, world, tracker=engine.Tracker())
            ours.append(time.perf_counter() - start)
            assert result.result == "SUCCESS", result
            steps, ticks = world.steps, result.ticks

            world.reset(scene, 0)
            start = time.perf_counter()
            for _ in range(steps):
                p.stepSimulation(physicsClientId=world.client)
            raw.append(time.perf_counter() - start)

            world.reset(scene, 0)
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
            hand.append(time.perf_counter() - start)
            assert world.steps == steps, (world.steps, steps)
    finally:
        world.close()
    mine, base, by_hand_s = min(ours), min(raw), min(hand)
    return [
        {
            "name": "pick-inspect-place episode vs raw PyBullet stepping",
            "ratio": mine / base,
            "goal": E2E_GOAL,
            "detail": (f"{ticks} ticks, {steps} physics steps: btuf {mine:.3f} s, raw stepSimulation {base:.3f} s "
                       f"({mine / steps * 1e6:.0f} vs {base / steps * 1e6:.0f} us/step)"),
        },
        {
            "name": "pick-inspect-place episode vs the same tree by hand in py_trees",
            "ratio": mine / by_hand_s,
            "goal": GOAL,
            "detail": f"btuf {mine:.3f} s, by hand (same skills, world.step) {by_hand_s:.3f} s",
        },
    ]


def run() -> list[dict]:
    from btuf_cli import compile as compiler
    from btuf_cli.plugins import load_registry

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
        results.append({
            "name": f"engine overhead, {n} leaves",
            "ratio": mine / base,
            "goal": GOAL,
            "detail": (f"{ticks} ticks: by hand {base * 1e3:.1f} ms ({base / ticks * 1e6:.1f} us/tick), "
                       f"btuf {mine * 1e3:.1f} ms, {changes} status changes traced"),
        })
        results.append({
            "name": f"engine loop + status tracking alone, {n} leaves",
            "ratio": track / base,
            "goal": GOAL,
            "detail": f"the hand-built tree ticked by btuf's engine: {track * 1e3:.1f} ms",
        })
    return results + end_to_end()


if __name__ == "__main__":
    for item in run():
        print(f"{item['name']}: {item['ratio']:.3f}x (goal <= {item['goal']}x)  {item['detail']}")
