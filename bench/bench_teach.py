"""Teaching by demonstration: what teaching costs, and what a learned skill costs a run.

Two rows:

- ``btuf teach`` of a 10 s demonstration (300 samples at 30 Hz) as a user runs it, minus
  a process that only starts btuf and imports what teaching imports (numpy,
  movement_primitives): the seconds teaching itself costs, goal < 1 s (ratio: those
  seconds over 1 s, goal <= 1). Medians of 3 runs each, in the same command.
- The phase-2 pick-inspect-place tree with a reach taught from ``examples/reach.keys``
  (recorded here, headless, at seed 0; frame object) in place of ReachObjectWithArm, on
  ``pick_place`` seeds 1-5: the median real-time factor, loading included, goal >= 15x;
  the hand-written tree's factor on the same seeds is in the detail.

``python bench/run.py teach``.
"""

from __future__ import annotations

import importlib.util
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _path in (ROOT, os.path.join(ROOT, "plugins", "btuf-pybullet")):
    if os.path.isdir(_path) and _path not in sys.path:
        sys.path.insert(0, _path)

GOAL_RTF = 15.0
SEEDS = range(1, 6)


def _btuf():
    return os.path.join(os.path.dirname(sys.executable), "btuf")


def _demo_text(seconds=10.0):
    from btuf_cli.learning import demo

    n = int(seconds * 30)
    rows = []
    for i in range(n):
        s = min(1.0, i / (n - 30))
        m = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        rows.append({"t": i / 30, "position": [0.35 + 0.13 * m, 0.03 * m, 0.85 - 0.2 * m],
                     "orientation": [1.0, 0.0, 0.0, 0.0], "gripper": 0.08, "joints": [0.0] * 7})
    bodies = {"object": {"position": [0.48, 0.03, 0.65], "orientation": [0, 0, math.sin(-0.02), math.cos(-0.02)]}}
    return demo.dumps({"simulator": "pybullet", "scene": "pick_place", "seed": 0, "bodies": bodies}, rows)


def _timed(argv, cwd, env):
    t0 = time.perf_counter()
    subprocess.run(argv, cwd=cwd, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def teach_cost() -> dict:
    with tempfile.TemporaryDirectory(prefix="btuf-bench-teach-") as folder:
        with open(os.path.join(folder, "d.jsonl"), "w") as handle:
            handle.write(_demo_text())
        env = dict(os.environ, BTUF_CACHE_DIR=os.path.join(folder, ".cache"))
        imports = [sys.executable, "-c", "import btuf_cli.cli, btuf_cli.learning.demo, btuf_cli.learning.teach"]
        _timed([_btuf(), "skills"], folder, env)  # warm the registry cache, as a user's second command finds it
        teach, base = [], []
        for i in range(3):
            base.append(_timed(imports, folder, env))
            teach.append(_timed([_btuf(), "teach", f"Reach{i}", "d.jsonl"], folder, env))
    beyond = statistics.median(teach) - statistics.median(base)
    from btuf_cli.learning import demo, teach as teaching

    shown = demo.parse(_demo_text().encode(), "d.jsonl")
    fits = []
    for _ in range(3):
        t0 = time.perf_counter()
        teaching.fit("Reach", [shown], "object")
        fits.append(time.perf_counter() - t0)
    return {"name": "btuf teach of a 10 s demonstration: seconds beyond imports, over 1 s", "ratio": beyond / 1.0,
            "goal": 1.0,
            "detail": f"btuf teach {statistics.median(teach):.3f} s, imports alone {statistics.median(base):.3f} s "
                      f"(medians of 3): {beyond:.3f} s teaching; the fit alone, in process: "
                      f"{statistics.median(fits) * 1000:.1f} ms"}


def _bench_episode():
    spec = importlib.util.spec_from_file_location("bench_episode", os.path.join(ROOT, "bench", "bench_episode.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _taught_reach(scene):
    """A reach recorded from examples/reach.keys at seed 0 and fitted (frame object)."""
    from btuf_cli.learning import demo, keys, teach, teleop
    from btuf_pybullet.world import World

    world = World(gui=False)
    try:
        world.reset(scene, 0)
        with open(os.path.join(ROOT, "examples", "reach.keys")) as handle:
            script = keys.Script(keys.parse(handle.read(), "examples/reach.keys"))
        took = teleop.session(world, script)
    finally:
        world.close()
    header = {"simulator": "pybullet", "scene": "pick_place", "seed": 0, "bodies": took["bodies"]}
    shown = demo.parse(demo.dumps(header, took["samples"]).encode(), "reach.jsonl")
    return teach.fit("ReachTaught", [shown], "object", requires=["!ArmBlockedByTable"],
                     achieves=["ObjectReachedWithArm"])


def learned_rtf() -> dict:
    from py_trees.common import Status

    from btuf_pybullet import skills
    from btuf_pybullet.learned import LearnedSkill
    from btuf_pybullet.world import World

    episode = _bench_episode()
    scene = episode.scene_path("pick_place")
    doc = _taught_reach(scene)
    runs = []
    for seed in SEEDS:
        t0 = time.perf_counter()
        world = World(gui=False)
        try:
            world.reset(scene, seed)
            original = skills.ReachObjectWithArm
            skills.ReachObjectWithArm = lambda w: LearnedSkill(w, doc)  # the tree with the learned reach
            try:
                root, behaviour = episode.build_tree(world, False)
            finally:
                skills.ReachObjectWithArm = original
            for _ in range(5000):
                root.tick_once()
                if root.status != Status.RUNNING:
                    break
                world.step()
            runs.append({"ok": behaviour.status == Status.SUCCESS, "sim": world.time,
                         "wall": time.perf_counter() - t0})
        finally:
            world.close()
    hand = [episode.episode(scene, seed, False) for seed in SEEDS]
    rtf = statistics.median(r["sim"] / r["wall"] for r in runs)
    hand_rtf = statistics.median(r["rtf"] for r in hand)
    return {"name": "pick-inspect-place with a taught reach on pick_place: real-time factor, loading included",
            "ratio": rtf, "goal": GOAL_RTF, "higher_is_better": True,
            "detail": f"median of seeds {SEEDS.start}-{SEEDS.stop - 1}; {sum(r['ok'] for r in runs)}/{len(runs)} "
                      f"succeeded; the hand-written tree on the same seeds: {hand_rtf:.1f}x"}


def run() -> list[dict]:
    try:
        import btuf_pybullet  # noqa: F401
    except ImportError:
        print("bench_teach: btuf-pybullet is not installed; the learned-skill row is skipped", file=sys.stderr)
        return [teach_cost()]
    return [teach_cost(), learned_rtf()]


if __name__ == "__main__":
    for row in run():
        print(row)
