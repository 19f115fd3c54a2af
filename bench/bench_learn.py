"""Learning a tree from a demonstration (``btuf learn``): what it costs beyond the imports.

The demonstration is ``examples/pick_inspect_place.keys`` recorded here, headless, at seed
0 of ``pick_place`` with its facts timeline (27 s, 819 samples: the whole task as a person
shows it), and a second row learns from it and a copy (two demonstrations, 55 s). Each row: the median of five in-process runs of what `btuf
learn` does after its imports — read the file, segment, explain, fit, plan, build the tree
— as a ratio to the goal of 1 s (goal <= 1.0). The detail gives, as the baseline measured
in the same run, the time to read the demonstration file alone, so a loaded machine shows
as both rising together.

``python bench/run.py learn``.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _path in (ROOT, os.path.join(ROOT, "plugins", "btuf-pybullet")):
    if os.path.isdir(_path) and _path not in sys.path:
        sys.path.insert(0, _path)

GOAL_SECONDS = 1.0
SCENE = os.path.join(ROOT, "scenes", "pick_place.toml")


def _record(path: Path) -> None:
    from btuf_cli.learning import demo, keys, teleop
    from btuf_pybullet.world import World

    world = World(gui=False)
    world.pictures = False
    try:
        world.reset(SCENE, 0)
        took = teleop.session(world, keys.Script(keys.read(Path(ROOT) / "examples" / "pick_inspect_place.keys")))
    finally:
        world.close()
    header = {"simulator": "pybullet", "scene": "pick_place", "seed": 0, "bodies": took["bodies"],
              "conditions": took["conditions"]}
    path.write_text(demo.dumps(header, took["samples"]))


def _learn(paths: list[Path], registry) -> tuple[float, int]:
    from btuf_cli.analysis.factflow import start_facts
    from btuf_cli.learning import demo
    from btuf_cli.treelearning import build, lesson

    wall = time.perf_counter()
    shown = [demo.read(p) for p in paths]
    declared, _ = start_facts(registry, "pybullet", "pick_place")
    learned = lesson.conclude(lesson.study(shown, registry, "pybullet", "pick_place", declared), [])
    tree = build.new_tree("bench", registry, learned)
    return time.perf_counter() - wall, len(tree.nodes)


def run() -> list[dict]:
    from btuf_cli.learning import demo
    from btuf_cli.plugins.registry import load_registry

    registry = load_registry()
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        one = Path(folder) / "demo.jsonl"
        _record(one)
        two = Path(folder) / "copy.jsonl"
        two.write_bytes(one.read_bytes())
        shown = demo.read(one)
        seconds = shown.samples[-1].t - shown.samples[0].t
        reading = statistics.median(_timed(lambda: demo.read(one)) for _ in range(5))
        for paths, what in (([one], "one demonstration"), ([one, two], "two demonstrations")):
            runs = [_learn(paths, registry) for _ in range(5)]
            took = statistics.median(t for t, _ in runs)
            rows.append({
                "name": f"learn: a tree from {what} ({seconds:.0f} s each), seconds beyond imports / 1 s",
                "ratio": took / GOAL_SECONDS,
                "goal": 1.0,
                "detail": (f"{took * 1000:.0f} ms for {len(shown.samples)} samples each, tree of {runs[0][1]} nodes; "
                           f"reading the demonstration alone, same run: {reading * 1000:.0f} ms"),
            })
    return rows


def _timed(action) -> float:
    wall = time.perf_counter()
    action()
    return time.perf_counter() - wall


if __name__ == "__main__":
    for row in run():
        print(row)
