"""Videos of runs: what one frame costs, and how little btuf adds to PyBullet's picture.

``btuf run --video`` takes a picture only when the simulated clock reaches the next
frame's time (``btuf_cli/running/video.py``), so a run's extra cost is frames × the
cost of one frame, whatever the tick rate. Measured here, interleaved and in one
process on the pick-and-place world: one 320×240 frame of each camera as a video takes
it (PyBullet's TinyRenderer, which needs no screen and no GPU, the RGB conversion and
the MP4 encoding), against PyBullet's own ``getCameraImage`` of the same view alone.

Goal: a video frame costs at most 1.3× PyBullet's bare picture (the ms are printed: a
run's video costs frames × that).
``python bench/run.py video`` or ``python bench/bench_video.py``.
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

ROUNDS = int(os.environ.get("BTUF_BENCH_ROUNDS", "30"))
GOAL = 1.3


def _bare_picture(world, camera: str) -> None:
    """PyBullet's own TinyRenderer picture of the view ``World.frame`` takes."""
    from btuf_pybullet.quiet_pybullet import p

    view, proj = world.camera_matrices(camera, 320, 240)
    p.getCameraImage(320, 240, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=world.client)


def run() -> list[dict]:
    import btuf_pybullet
    from btuf_pybullet.world import World

    from btuf_cli.running.video import Video

    scene = os.path.join(os.path.dirname(btuf_pybullet.__file__), "scenes", "pick_place.toml")
    world = World()
    world.reset(scene, 0)
    results = []
    with tempfile.TemporaryDirectory() as folder:
        for camera in world.cameras:
            video = Video(world, Path(folder) / f"{camera}.mp4", fps=10, camera=camera)
            bare, frames = [], []
            for _ in range(ROUNDS):
                start = time.perf_counter()
                _bare_picture(world, camera)
                bare.append(time.perf_counter() - start)
                start = time.perf_counter()
                video.take()
                frames.append(time.perf_counter() - start)
            video.close()
            base, frame = statistics.median(bare), statistics.median(frames)
            results.append({
                "name": f"a video frame ({camera} camera, 320x240, encoded) vs PyBullet's picture alone",
                "ratio": frame / base,
                "goal": GOAL,
                "detail": f"frame {frame * 1000:.1f} ms, getCameraImage {base * 1000:.1f} ms",
            })
    world.close()
    return results


if __name__ == "__main__":
    for row in run():
        print(f"{row['name']}: {row['ratio']:.1f}x (goal <= {row['goal']:g}x)  {row['detail']}")
