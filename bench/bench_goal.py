"""What the final goal check and the promise checks add to an episode's wall time.

Headless episodes of the thesis's trees in the btuf-pybullet world, each run by btuf
as ``btuf run`` runs it (``episodes.episode``: build, tick, check, report) twice back to
back: with the checks on (the default) and with both switched off
(``Spec(check_goal=False, check_promises=False)``), the order alternating from pair to
pair. Episodes: the phase-2 tree on ``pick_place`` (seeds 0-2) and the phase-3 tree
(with the chained ObstacleRemoved branch) on ``pick_place_obstacle`` (seeds 0-1). The
time is the whole episode but for loading the world (``sim.reset``), which would only
dilute the checks' share. Reported: the median of the pairs' ratios (checks on / off),
goal <= 1.02; the detail adds the ratio of the fastest runs, the time spent inside the
checks themselves (timed by wrapping them) as a share of the episodes, and whether both
sides ran alike (same ticks and results; every goal held with the checks on).

``python bench/run.py goal`` or ``python bench/bench_goal.py``.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for _path in (ROOT, ROOT / "plugins" / "btuf-pybullet"):  # a source checkout, uninstalled
    if _path.is_dir() and str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

GOAL = 1.02
ROUNDS = 5
PICK_INSPECT_PLACE = ["FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper",
                      "LiftObjectFromTableWithArm", "InspectObjectWhileLiftedFromTable", "PlaceObjectOnTable"]


def trees():
    """(name, tree, scene, seeds): the phase-2 and phase-3 trees, built with btuf's edits."""
    from btuf_cli import edits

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


def run() -> list[dict]:
    try:
        import btuf_pybullet  # noqa: F401
    except ImportError:
        print("bench_goal: btuf-pybullet is not installed; goal-check benchmark skipped", file=sys.stderr)
        return []
    from btuf_cli import compile as compiler
    from btuf_cli import goals, promises, store
    from btuf_cli.episodes import Spec, episode, make_world
    from btuf_cli.plugins import load_registry

    registry = load_registry(no_plugins=False)
    sim = make_world(registry, "pybullet", False)
    loading = Stopwatch()
    loading.wrap(sim, "reset")
    inside = Stopwatch()  # the checks themselves, on the "on" side only
    inside.wrap(goals, "check")
    inside.wrap(promises.Promises, "__call__")

    def timed(spec, seed, plan) -> tuple[float, dict]:
        loading.seconds = 0.0
        start = time.perf_counter()
        data = episode(spec, seed, registry, sim, plan)
        return time.perf_counter() - start - loading.seconds, data

    ratios, totals, fastest, checks, alike = [], {"on": 0.0, "off": 0.0}, {"on": 0.0, "off": 0.0}, 0.0, True
    ticks = checked = 0
    try:
        for _name, tree, scene_name, seeds in trees():
            scene = registry.entries["scenes"][scene_name][0].path
            text = store.dumps(tree)
            plan = compiler.plan(tree, registry, "pybullet")
            on = Spec(text, "t.toml", "pybullet", scene)
            off = Spec(text, "t.toml", "pybullet", scene, check_goal=False, check_promises=False)
            for seed in seeds:
                episode(on, seed, registry, sim, plan)  # warm-up: imports, caches
                best = {"on": float("inf"), "off": float("inf")}
                for round_number in range(ROUNDS):
                    pair = {}
                    for side in (("on", "off") if round_number % 2 == 0 else ("off", "on")):
                        before = inside.seconds
                        pair[side] = timed(on if side == "on" else off, seed, plan)
                        if side == "on":
                            checks += inside.seconds - before
                    (t_on, d_on), (t_off, d_off) = pair["on"], pair["off"]
                    alike = alike and d_on["ticks"] == d_off["ticks"] and d_on["result"] == d_off["result"]
                    alike = alike and d_on["goal_met"] is True and d_off["goal"] is None
                    ratios.append(t_on / t_off)
                    best = {"on": min(best["on"], t_on), "off": min(best["off"], t_off)}
                    totals["on"] += t_on
                    totals["off"] += t_off
                    ticks += d_on["ticks"]
                    checked += 1
                fastest = {side: fastest[side] + best[side] for side in fastest}
    finally:
        inside.restore()
        loading.restore()
        sim.close()
    return [{
        "name": "an episode with the final goal check and the promise checks vs the same episode without",
        "ratio": statistics.median(ratios),
        "goal": GOAL,
        "detail": (f"{checked} back-to-back pairs (phase 2 on pick_place, seeds 0-2; phase 3 on "
                   f"pick_place_obstacle, seeds 0-1; {ROUNDS} rounds), {ticks} ticks: {totals['on']:.3f} s with "
                   f"the checks, {totals['off']:.3f} s without (loading excluded); inside the checks "
                   f"{checks * 1e3:.1f} ms = {checks / totals['on']:.3%} of the episodes; pairs "
                   f"{min(ratios):.3f}-{max(ratios):.3f}; fastest runs per seed {fastest['on']:.3f} s vs "
                   f"{fastest['off']:.3f} s = {fastest['on'] / fastest['off']:.3f}x; "
                   f"{'both sides ran alike, every goal held' if alike else 'THE SIDES DIFFERED'}"),
    }]


if __name__ == "__main__":
    for result in run():
        print(f"{result['name']}: {result['ratio']:.3f}x (goal <= {result['goal']}x)  {result['detail']}")
