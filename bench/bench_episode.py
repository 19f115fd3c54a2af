"""Whole episodes in the btuf-pybullet world: simulated seconds per wall second (real-time factor).

Headless (DIRECT) pick-inspect-place episodes, the thesis's phase-2 tree in the
guided structure btuf compiles, built here in py_trees with the plugin's skills
and ticked like btuf's engine does (``root.tick_once(); world.step()``). Timed
per episode from ``World()`` creation and scene loading to the root's end, so
loading is included. Two rows:

- scene ``pick_place``, the plain tree, seeds 0-4;
- scene ``pick_place_obstacle`` with the chained ObstacleRemoved branch
  (RemoveObstacleWithGripper first), seeds 0-2.

Reported: the median real-time factor (simulated / wall) over the episodes;
goal >= 15x. The tree's overhead over raw physics is ``bench_engine.py``'s
end-to-end row (a raw loop replaying the same motor commands); it is not
repeated here.

``python bench/run.py episode``, or for a table of single episodes
``python bench/bench_episode.py [--episodes 5] [--scene pick_place|pick_place_obstacle] [--seed 0] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _path in (ROOT, os.path.join(ROOT, "plugins", "btuf-pybullet")):  # a source checkout, uninstalled
    if os.path.isdir(_path) and _path not in sys.path:
        sys.path.insert(0, _path)

GOAL = 15.0
ACTIONS = ["FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper",
           "LiftObjectFromTableWithArm", "InspectObjectWhileLiftedFromTable", "PlaceObjectOnTable"]
ROWS = (("pick_place", range(0, 5)), ("pick_place_obstacle", range(0, 3)))


def build_tree(world, chain_obstacle):
    """The guided structure btuf compiles (see the plugin README)."""
    import py_trees

    from btuf_pybullet import conditions, skills

    leaves = [getattr(skills, name)(world) for name in ACTIONS]
    if chain_obstacle:
        leaves.insert(1, py_trees.composites.Selector("chain", memory=False, children=[
            conditions.ObstacleRemoved(world),
            py_trees.composites.Sequence("remove", memory=True, children=[skills.RemoveObstacleWithGripper(world)]),
        ]))
    actions = py_trees.composites.Sequence("actions", memory=True, children=leaves)
    goal = py_trees.composites.Selector("goal", memory=False,
                                        children=[conditions.ObjectPlacedOnTable(world), actions])
    behaviour = py_trees.composites.Sequence("behaviour", memory=True, children=[goal, skills.Idler(world)])
    reset = py_trees.decorators.SuccessIsFailure("reset", child=skills.Idler(world, name="Idler reset"))
    return py_trees.composites.Selector("root", memory=True, children=[behaviour, reset]), behaviour


def episode(scene, seed, chain_obstacle):
    from py_trees.common import Status

    from btuf_pybullet.world import World

    t0 = time.perf_counter()
    world = World(gui=False)
    try:
        world.reset(scene, seed)
        t_loaded = time.perf_counter()
        root, behaviour = build_tree(world, chain_obstacle)
        ticks = 0
        for ticks in range(1, 5000):
            root.tick_once()
            if root.status != Status.RUNNING:
                break
            world.step()
        t_done = time.perf_counter()
        out = {
            "seed": seed, "ok": behaviour.status == Status.SUCCESS, "ticks": ticks,
            "physics_steps": world.steps, "sim_s": world.time, "wall_s": t_done - t0, "load_s": t_loaded - t0,
        }
    finally:
        world.close()
    out["rtf"] = out["sim_s"] / out["wall_s"]
    return out


def scene_path(name):
    import btuf_pybullet

    return os.path.join(os.path.dirname(btuf_pybullet.__file__), "scenes", f"{name}.toml")


def episodes(name, seeds):
    return [episode(scene_path(name), seed, name == "pick_place_obstacle") for seed in seeds]


def summarize(name, runs):
    return {
        "scene": name, "episodes": len(runs), "succeeded": sum(r["ok"] for r in runs),
        "median_wall_s": statistics.median(r["wall_s"] for r in runs),
        "median_sim_s": statistics.median(r["sim_s"] for r in runs),
        "median_rtf": statistics.median(r["rtf"] for r in runs),
        "median_ticks": statistics.median(r["ticks"] for r in runs),
        "median_physics_steps": statistics.median(r["physics_steps"] for r in runs),
        "median_load_s": statistics.median(r["load_s"] for r in runs),
        "runs": runs,
    }


def run() -> list[dict]:
    try:
        import btuf_pybullet  # noqa: F401
    except ImportError:
        print("bench_episode: btuf-pybullet is not installed; episode benchmark skipped", file=sys.stderr)
        return []
    results = []
    for name, seeds in ROWS:
        s = summarize(name, episodes(name, seeds))
        tree = "pick-inspect-place" + (" with the chained obstacle branch" if name == "pick_place_obstacle" else "")
        results.append({
            "name": f"{tree} on {name}: real-time factor, loading included",
            "ratio": s["median_rtf"],
            "goal": GOAL,
            "higher_is_better": True,
            "detail": (f"median of seeds {seeds.start}-{seeds.stop - 1}: {s['median_sim_s']:.1f} s simulated "
                       f"({s['median_ticks']:.0f} ticks, {s['median_physics_steps']:.0f} physics steps) in "
                       f"{s['median_wall_s']:.3f} s wall, {s['median_load_s']:.3f} s of it loading; "
                       f"{s['succeeded']}/{s['episodes']} succeeded"),
        })
    return results


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--scene", default="pick_place", choices=("pick_place", "pick_place_obstacle"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args(argv)
    summary = summarize(args.scene, episodes(args.scene, range(args.seed, args.seed + args.episodes)))
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    header = ("seed", "ok", "ticks", "steps", "sim s", "wall s", "load s", "RTF")
    print(" ".join(f"{h:>7}" for h in header))
    for r in summary["runs"]:
        row = (r["seed"], "y" if r["ok"] else "n", r["ticks"], r["physics_steps"], f"{r['sim_s']:.2f}",
               f"{r['wall_s']:.3f}", f"{r['load_s']:.3f}", f"{r['rtf']:.1f}")
        print(" ".join(f"{v:>7}" for v in row))
    print(f"median: {summary['median_sim_s']:.2f} s simulated in {summary['median_wall_s']:.3f} s wall"
          f" = {summary['median_rtf']:.1f}x real time (goal >= {GOAL:g}x);"
          f" {summary['median_physics_steps']:.0f} physics steps;"
          f" {summary['succeeded']}/{summary['episodes']} succeeded")
    return 0


if __name__ == "__main__":
    sys.exit(main())
