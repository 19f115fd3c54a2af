"""Replaying a demonstration for its facts timeline (``btuf demo facts``): how much faster
than real time it runs.

The demonstration is ``examples/pick_inspect_place.keys`` recorded here, headless, at seed
0 of ``pick_place`` (about 27 s simulated), its facts then dropped, as one recorded
elsewhere would come. One row: the median real-time factor (simulated seconds over wall
seconds) of the replay itself, in process, three times; goal >= 15x. The detail also
gives the replay from the hand's poses alone (inverse kinematics every tick) and, as the
baseline measured in the same run, the factor of the phase-2 tree's episode on the same
scene and seed (bench_episode.py; 29x on the machine of the README's table), so a loaded
machine shows as both factors falling together.

``python bench/run.py replay``.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _path in (ROOT, os.path.join(ROOT, "plugins", "btuf-pybullet")):
    if os.path.isdir(_path) and _path not in sys.path:
        sys.path.insert(0, _path)

GOAL_RTF = 15.0
SCENE = os.path.join(ROOT, "scenes", "pick_place.toml")


def _recorded(world):
    """The demonstration as `btuf demo record --keys` writes it, without its facts."""
    from btuf_cli.learning import demo, keys, teleop

    world.reset(SCENE, 0)
    took = teleop.session(world, keys.Script(keys.read(Path(ROOT) / "examples" / "pick_inspect_place.keys")))
    samples = [{k: v for k, v in s.items() if k != "facts"} for s in took["samples"]]
    text = demo.dumps({"simulator": "pybullet", "scene": "pick_place", "seed": 0, "bodies": took["bodies"]}, samples)
    return demo.parse(text.encode(), "bench.jsonl")


def _without_joints(shown):
    import dataclasses

    return dataclasses.replace(shown, samples=tuple(dataclasses.replace(s, joints=()) for s in shown.samples))


def _replay_rtf(world, shown) -> tuple[float, int]:
    from btuf_cli.learning import replay

    world.reset(SCENE, 0)
    t0, wall = world.time, time.perf_counter()
    rows = replay.replay(world, shown)
    wall = time.perf_counter() - wall
    changes = sum(a["facts"] != b["facts"] for a, b in zip(rows, rows[1:]))
    return (world.time - t0) / wall, changes


def _episode_rtf() -> float:
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_episode", os.path.join(ROOT, "bench", "bench_episode.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return statistics.median(module.episode(SCENE, 0, False)["rtf"] for _ in range(3))


def run() -> list[dict]:
    from btuf_pybullet.world import World

    world = World(gui=False)
    world.pictures = False
    try:
        shown = _recorded(world)
        seconds = shown.samples[-1].t - shown.samples[0].t
        runs = [_replay_rtf(world, shown) for _ in range(3)]
        rtf = statistics.median(r for r, _ in runs)
        ik_rtf, ik_changes = _replay_rtf(world, _without_joints(shown))
    finally:
        world.close()
    episode = _episode_rtf()
    return [{
        "name": "demo facts: replaying a demonstration for its facts timeline, real-time factor",
        "ratio": rtf,
        "goal": GOAL_RTF,
        "higher_is_better": True,
        "detail": (f"{seconds:.1f} s demonstration, {len(shown.samples)} samples, {runs[0][1]} changes of facts; "
                   f"from hand poses by IK {ik_rtf:.1f}x ({ik_changes} changes); "
                   f"the phase-2 episode, same run: {episode:.1f}x"),
    }]


if __name__ == "__main__":
    for row in run():
        print(row)
