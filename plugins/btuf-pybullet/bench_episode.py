"""Benchmark: one headless pick-inspect-place episode, scene loading included.

Reports per episode: simulated seconds, wall seconds, real-time factor
(simulated / wall), ticks and raw physics steps; and, as the baseline measured
in the same run, the same number of bare ``stepSimulation`` calls on the same
world (no tree, no IK, no guards), so the tree's overhead is a ratio.

    python bench_episode.py [--episodes 5] [--scene pick_place|pick_place_obstacle] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

# Run from a source checkout, here (plugins/btuf-pybullet/) or from bench/: find both packages.
HERE = os.path.dirname(os.path.abspath(__file__))
for path in (os.path.join(HERE, "..", ".."), os.path.join(HERE, ".."),
             os.path.join(HERE, "..", "plugins", "btuf-pybullet"), HERE):
    path = os.path.normpath(path)
    if os.path.isdir(os.path.join(path, "btuf_pybullet")) or os.path.isdir(os.path.join(path, "btuf_cli")):
        sys.path.insert(0, path)

ACTIONS = ["FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper",
           "LiftObjectFromTableWithArm", "InspectObjectWhileLiftedFromTable", "PlaceObjectOnTable"]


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
        "seed": seed, "ok": behaviour.status == Status.SUCCESS, "ticks": ticks, "physics_steps": world.steps,
        "sim_s": world.time, "wall_s": t_done - t0, "load_s": t_loaded - t0,
    }
    out["rtf"] = out["sim_s"] / out["wall_s"]
    # Baseline in the same run: bare physics steps on the same world.
    import pybullet as p

    steps = world.steps
    t1 = time.perf_counter()
    for _ in range(steps):
        p.stepSimulation(physicsClientId=world.client)
    out["bare_physics_s"] = time.perf_counter() - t1
    world.close()
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--scene", default="pick_place")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args(argv)
    import btuf_pybullet

    scene = os.path.join(os.path.dirname(btuf_pybullet.__file__), "scenes", f"{args.scene}.toml")
    chain = args.scene == "pick_place_obstacle"
    runs = [episode(scene, args.seed + i, chain) for i in range(args.episodes)]
    summary = {
        "scene": args.scene, "episodes": len(runs), "succeeded": sum(r["ok"] for r in runs),
        "median_wall_s": statistics.median(r["wall_s"] for r in runs),
        "median_sim_s": statistics.median(r["sim_s"] for r in runs),
        "median_rtf": statistics.median(r["rtf"] for r in runs),
        "median_physics_steps": statistics.median(r["physics_steps"] for r in runs),
        "median_load_s": statistics.median(r["load_s"] for r in runs),
        "overhead_vs_bare_physics": statistics.median(r["wall_s"] / r["bare_physics_s"] for r in runs),
        "runs": runs,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    header = ("seed", "ok", "ticks", "steps", "sim s", "wall s", "load s", "RTF", "bare s")
    print(" ".join(f"{h:>7}" for h in header))
    for r in runs:
        row = (r["seed"], "y" if r["ok"] else "n", r["ticks"], r["physics_steps"], f"{r['sim_s']:.2f}",
               f"{r['wall_s']:.3f}", f"{r['load_s']:.3f}", f"{r['rtf']:.1f}", f"{r['bare_physics_s']:.3f}")
        print(" ".join(f"{v:>7}" for v in row))
    print(f"median: {summary['median_sim_s']:.2f} s simulated in {summary['median_wall_s']:.3f} s wall"
          f" = {summary['median_rtf']:.1f}x real time (goal >= 15x);"
          f" {summary['median_physics_steps']:.0f} physics steps;"
          f" episode wall / bare physics steps = {summary['overhead_vs_bare_physics']:.2f};"
          f" {summary['succeeded']}/{summary['episodes']} succeeded")
    return 0


if __name__ == "__main__":
    sys.exit(main())
