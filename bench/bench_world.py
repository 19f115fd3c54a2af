"""World files: saving and restoring the pick-and-place world (``btuf run --world``).

Goal: saving and restoring the world each cost < 20 ms. Measured, interleaved and in one
process, against the baseline every run pays anyway: building the scene
(``World.reset`` of ``pick_place_obstacle``, ~150 ms here). Rows:

- *save*: ``world.capture`` (PyBullet's ``saveBullet`` and the rest of the state) plus
  ``world.encode`` and the atomic, synced write of the file;
- *restore*: reading and checking the file (``world.decode``) plus ``world.restore``
  beyond the scene build it includes (restore time minus reset time, medians).

Each goal is a ratio to the reset: 0.1x (15 ms at a 150 ms reset; the ms are printed).

A third row is the first scene build of a process, as every ``btuf run`` pays it, for a
world no one draws (``World.pictures = False``: no visual meshes) against one that is
drawn, each in a fresh process, interleaved; goal <= 0.5x.

``python bench/run.py world`` or ``python bench/bench_world.py``.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _path in (ROOT, os.path.join(ROOT, "plugins", "btuf-pybullet")):  # a source checkout, uninstalled
    if os.path.isdir(_path) and _path not in sys.path:
        sys.path.insert(0, _path)

ROUNDS = int(os.environ.get("BTUF_BENCH_ROUNDS", "15"))
GOAL = 0.1


def _world_mid_run():
    """The obstacle world after the phase-2 tree's failure: arm at home, contacts, a blackboard."""
    import btuf_pybullet
    from btuf_pybullet import board
    from btuf_pybullet.world import World

    scene = os.path.join(os.path.dirname(btuf_pybullet.__file__), "scenes", "pick_place_obstacle.toml")
    world = World()
    world.reset(scene, 0)
    world.robot.command([0.0, -0.38, 0.0, -1.466, 0.0, 1.087, 0.785])
    world.robot.grip(0.04)
    for _ in range(120):
        world.step()
    board.publish("FreeArmFromUnderneathTable", "SUCCESS")
    return world, scene


FIRST_BUILD = """
import sys, time
sys.path[:0] = sys.argv[3:]
from btuf_pybullet.world import World
world = World()
world.pictures = sys.argv[2] == "drawn"
start = time.perf_counter()
world.reset(sys.argv[1], 0)
print(time.perf_counter() - start)
"""


def _first_builds(scene: str) -> tuple[float, float]:
    """Medians of the first ``reset`` in a fresh process: (no pictures, drawn)."""
    import subprocess

    times: dict[str, list[float]] = {"plain": [], "drawn": []}
    paths = [ROOT, os.path.join(ROOT, "plugins", "btuf-pybullet")]
    for _ in range(ROUNDS):
        for kind in times:
            out = subprocess.run([sys.executable, "-c", FIRST_BUILD, scene, kind, *paths], capture_output=True,
                                 text=True, check=True).stdout
            times[kind].append(float(out.split()[-1]))
    return statistics.median(times["plain"]), statistics.median(times["drawn"])


def run() -> list[dict]:
    from btuf_cli.running import world as worlds

    world, scene = _world_mid_run()
    folder = Path(tempfile.mkdtemp(prefix="btuf-bench-world-"))
    path = folder / "w.json"
    times: dict[str, list[float]] = {"reset": [], "save": [], "restore": []}
    try:
        doc = worlds.capture(world, "pybullet", "pick_place_obstacle", scene, 0, 1)
        worlds.write(path, doc)
        other = _world_mid_run()[0]  # restores go into a second world, as a new process would
        for _ in range(ROUNDS):
            start = time.perf_counter()
            saved = worlds.capture(world, "pybullet", "pick_place_obstacle", scene, 0, 1)
            worlds.write(path, saved)
            times["save"].append(time.perf_counter() - start)

            start = time.perf_counter()
            other.reset(scene, 0)
            times["reset"].append(time.perf_counter() - start)

            start = time.perf_counter()
            loaded = worlds.decode(path.read_text(), str(path))
            worlds.restore(other, loaded, scene, str(path))
            times["restore"].append(time.perf_counter() - start)
        assert other.bodies() == world.bodies(), "the restored world differs from the saved one"
        other.close()
    finally:
        world.close()
        for name in os.listdir(folder):
            os.unlink(folder / name)
        os.rmdir(folder)
    med = {k: statistics.median(v) for k, v in times.items()}
    extra = max(med["restore"] - med["reset"], 0.0)
    size = len(worlds.encode(doc))
    detail = (f"reset {med['reset'] * 1e3:.1f} ms, save {med['save'] * 1e3:.1f} ms, restore {med['restore'] * 1e3:.1f} "
              f"ms = reset + {extra * 1e3:.1f} ms; file {size / 1024:.0f} KiB; median of {ROUNDS}")
    plain, drawn = _first_builds(scene)
    return [
        {"name": "save the pick-and-place world vs building its scene", "ratio": med["save"] / med["reset"],
         "goal": GOAL, "detail": detail},
        {"name": "restore it (beyond the scene build) vs building its scene", "ratio": extra / med["reset"],
         "goal": GOAL, "detail": ""},
        {"name": "a process's first scene build, no pictures vs drawn", "ratio": plain / drawn, "goal": 0.5,
         "detail": f"{plain * 1e3:.0f} ms vs {drawn * 1e3:.0f} ms; median of {ROUNDS} fresh processes each"},
    ]


if __name__ == "__main__":
    for row in run():
        print(f"{row['name']}: {row['ratio']:.3f}x (goal <= {row['goal']}x)  {row['detail']}")
