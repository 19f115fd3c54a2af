"""What the final goal check and the promise checks add to an episode's wall time.

Headless episodes of the thesis's trees in the btuf-pybullet world, each run by btuf
as ``btuf run`` runs it (``episodes.episode``: build, tick, check, report), with the
checks on (the default) and with both switched off (``Spec(check_goal=False,
check_promises=False)``). Episodes: the phase-2 tree on ``pick_place`` (seeds 0-2) and
the phase-3 tree (with the chained ObstacleRemoved branch) on ``pick_place_obstacle``
(seeds 0-1).

The checks cost about a thousandth of an episode, while this shared machine's speed
jumps by 10-50 % from one episode to the next; two episodes run one after the other
cannot resolve 2 %. So each pair runs its two episodes *in lock step*: two worlds, two
threads, one tick of one episode, then one tick of the other (``episode``'s live view
hands over the turn after every tick; each side keeps its own py_trees blackboard).
A burst of machine noise, milliseconds long, then falls on both sides alike. A side's
time is the sum of its turns: the whole episode but for loading the world
(``sim.reset``). Reported: the median of the pairs' ratios (checks on / off), goal
<= 1.02; the on and off sides swap threads and turn order from pair to pair. The detail
adds the time spent inside the checks themselves (timed by wrapping them) as a share of
the episodes, and whether both sides ran alike (the same ticks and results as an
episode run on its own; every goal held with the checks on).

``python bench/run.py goal`` or ``python bench/bench_goal.py``.
"""

from __future__ import annotations

import statistics
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for _path in (ROOT, ROOT / "plugins" / "btuf-pybullet"):  # a source checkout, uninstalled
    if _path.is_dir() and str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

GOAL = 1.02
ROUNDS = 6  # even: each side runs first and in each world equally often
PICK_INSPECT_PLACE = ["FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper",
                      "LiftObjectFromTableWithArm", "InspectObjectWhileLiftedFromTable", "PlaceObjectOnTable"]


def trees():
    """(name, tree, scene, seeds): the phase-2 and phase-3 trees, built with btuf's edits."""
    from btuf_cli.document import edits

    phase2 = edits.new_guided("pick-inspect-place")
    phase2, _ = edits.add_leaf(phase2, "condition", "ObjectPlacedOnTable")
    for skill in PICK_INSPECT_PLACE:
        phase2, _ = edits.add_leaf(phase2, "action", skill)
    phase3, _ = edits.chain(phase2, "ObstacleRemoved", [("RemoveObstacleWithGripper", {})], at=1)
    return [("phase 2", phase2, "pick_place", (0, 1, 2)), ("phase 3", phase3, "pick_place_obstacle", (0, 1))]


class Stopwatch:
    """Seconds spent inside some functions (wrapped in place, unwrapped by ``restore``)."""

    def __init__(self):
        self.seconds, self._undo = 0.0, []

    def wrap(self, owner, name):
        original = getattr(owner, name)

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start

        setattr(owner, name, timed)
        self._undo.append((owner, name, original))

    def restore(self):
        for owner, name, original in reversed(self._undo):
            setattr(owner, name, original)
        self._undo.clear()


BOARD = ("storage", "metadata", "clients", "activity_stream")  # py_trees' process-wide blackboard


class LockStep:
    """Two episodes in two threads, ticked in turn; each side's time is the sum of its turns."""

    def __init__(self):
        self.turn = 0
        self.changed = threading.Condition()
        self.seconds = [0.0, 0.0]
        self.finished = [False, False]
        self.boards = [({}, {}, {}, None), ({}, {}, {}, None)]
        self.began = [0.0, 0.0]

    def take(self, side: int) -> None:
        """Wait for ``side``'s turn, then bring in its blackboard and start its clock."""
        from py_trees.blackboard import Blackboard

        with self.changed:
            self.changed.wait_for(lambda: self.turn == side)
        for name, value in zip(BOARD, self.boards[side]):
            setattr(Blackboard, name, value)
        self.began[side] = time.perf_counter()

    def give(self, side: int, finished: bool = False) -> None:
        """Stop ``side``'s clock, put its blackboard aside and hand the turn over."""
        from py_trees.blackboard import Blackboard

        self.seconds[side] += time.perf_counter() - self.began[side]
        self.boards[side] = tuple(getattr(Blackboard, name) for name in BOARD)
        with self.changed:
            self.finished[side] = finished
            if not self.finished[1 - side]:
                self.turn = 1 - side
            self.changed.notify_all()

    def run(self, jobs) -> list:
        """Run two ``job(view)`` callables in lock step; their results, in order."""
        from py_trees.blackboard import Blackboard

        saved = tuple(getattr(Blackboard, name) for name in BOARD)
        results: list = [None, None]
        errors: list = []

        def body(side):
            self.take(side)
            try:
                results[side] = jobs[side](_Turns(self, side))
            except BaseException as exc:  # noqa: BLE001 - reported after both threads ended
                errors.append(exc)
            finally:
                self.give(side, finished=True)

        threads = [threading.Thread(target=body, args=(side,)) for side in (0, 1)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        for name, value in zip(BOARD, saved):
            setattr(Blackboard, name, value)
        if errors:
            raise errors[0]
        return results


class _Turns:
    """The live view ``episode`` accepts: after every tick it hands the turn to the other side."""

    def __init__(self, lock: LockStep, side: int):
        self.lock, self.side = lock, side

    def attach(self, compiled, tracker=None):
        pass

    def tick(self, tick, final=False):
        self.lock.give(self.side)
        self.lock.take(self.side)


def run() -> list[dict]:
    try:
        import btuf_pybullet  # noqa: F401
    except ImportError:
        print("bench_goal: btuf-pybullet is not installed; goal-check benchmark skipped", file=sys.stderr)
        return []
    from btuf_cli.running import compile as compiler
    from btuf_cli.running import goals, promises
    from btuf_cli.document import store
    from btuf_cli.running.episodes import Spec, episode, make_world
    from btuf_cli.plugins.registry import load_registry

    registry = load_registry(no_plugins=False)
    sims = [make_world(registry, "pybullet", False) for _ in range(2)]
    loading = [Stopwatch(), Stopwatch()]
    for sim, watch in zip(sims, loading):
        watch.wrap(sim, "reset")
    inside = Stopwatch()  # the checks themselves, on the "on" side only
    inside.wrap(goals, "check")
    inside.wrap(promises.Promises, "__init__")
    inside.wrap(promises.Promises, "__call__")

    ratios, totals, alike = [], {"on": 0.0, "off": 0.0}, True
    ticks = pairs = 0
    try:
        for _name, tree, scene_name, seeds in trees():
            scene = registry.entries["scenes"][scene_name][0].path
            text = store.dumps(tree)
            plan = compiler.plan(tree, registry, "pybullet")
            spec = {"on": Spec(text, "t.toml", "pybullet", scene),
                    "off": Spec(text, "t.toml", "pybullet", scene, check_goal=False, check_promises=False)}
            for seed in seeds:
                alone = episode(spec["on"], seed, registry, sims[0], plan)  # also a warm-up
                for round_number in range(ROUNDS):
                    sides = ("on", "off") if round_number % 2 == 0 else ("off", "on")
                    lock = LockStep()
                    for watch in loading:
                        watch.seconds = 0.0
                    jobs = [lambda view, side=side, sim=sim: episode(spec[side], seed, registry, sim, plan, live=view)
                            for side, sim in zip(sides, sims)]
                    data = dict(zip(sides, lock.run(jobs)))
                    took = {side: lock.seconds[i] - loading[i].seconds for i, side in enumerate(sides)}
                    alike = alike and all(data[s]["ticks"] == alone["ticks"] and data[s]["result"] == alone["result"]
                                          for s in sides)
                    alike = alike and data["on"]["goal_met"] is True and data["off"]["goal"] is None
                    ratios.append(took["on"] / took["off"])
                    for side in sides:
                        totals[side] += took[side]
                    ticks += alone["ticks"]
                    pairs += 1
    finally:
        inside.restore()
        for watch in loading:
            watch.restore()
        for sim in sims:
            sim.close()
    return [{
        "name": "an episode with the final goal check and the promise checks vs the same episode without",
        "ratio": statistics.median(ratios),
        "goal": GOAL,
        "detail": (f"{pairs} pairs in lock step (phase 2 on pick_place, seeds 0-2; phase 3 on pick_place_obstacle, "
                   f"seeds 0-1; {ROUNDS} rounds), {ticks} ticks a side: {totals['on']:.3f} s with the checks, "
                   f"{totals['off']:.3f} s without (loading excluded); inside the checks "
                   f"{inside.seconds * 1e3:.1f} ms = {inside.seconds / totals['on']:.3%} of the episodes; pairs "
                   f"{min(ratios):.3f}-{max(ratios):.3f}; "
                   f"{'both sides ran alike, every goal held' if alike else 'THE SIDES DIFFERED'}"),
    }]


if __name__ == "__main__":
    for result in run():
        print(f"{result['name']}: {result['ratio']:.3f}x (goal <= {result['goal']}x)  {result['detail']}")
