"""Which of PyBullet's renderers makes a video frame fastest on a machine without a GPU?

``btuf run --video`` uses TinyRenderer, PyBullet's CPU rasteriser. The other renderer that
needs no screen is PyBullet's EGL plugin (``eglRenderer``), which draws with OpenGL through
EGL; without a GPU, Mesa serves it in software (llvmpipe). Each is measured in a process
of its own, since the plugin, once loaded, takes over every picture of its world (and must
be loaded before the bodies, or it draws an empty scene). A trial with no goal: it says
whether switching would pay, and `btuf run --video` keeps TinyRenderer while it does not.
``python bench/run.py renderers``.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ROUNDS = int(os.environ.get("BTUF_BENCH_ROUNDS", "30"))


def _one(renderer: str) -> dict:
    """Median milliseconds of one 320×240 picture of the wide camera with ``renderer``."""
    sys.path.insert(0, os.path.join(ROOT, "plugins", "btuf-pybullet"))
    import pkgutil

    import btuf_pybullet
    from btuf_pybullet.quiet_pybullet import p
    from btuf_pybullet.world import World

    world = World()
    if renderer == "egl":
        plugin = pkgutil.get_loader("eglRenderer")
        if plugin is None or p.loadPlugin(plugin.get_filename(), "_eglRendererPlugin",
                                          physicsClientId=world.client) < 0:
            return {"error": "the EGL plugin did not load (no libEGL?)"}
    world.reset(os.path.join(os.path.dirname(btuf_pybullet.__file__), "scenes", "pick_place.toml"), 0)
    view, proj = world.camera_matrices("wide", 320, 240)
    times = []
    for _ in range(ROUNDS):
        start = time.perf_counter()
        p.getCameraImage(320, 240, view, proj, renderer=p.ER_TINY_RENDERER if renderer == "tiny"
                         else p.ER_BULLET_HARDWARE_OPENGL, physicsClientId=world.client)
        times.append(time.perf_counter() - start)
    return {"ms": statistics.median(times) * 1000}


def _measure(renderer: str) -> dict:
    proc = subprocess.run([sys.executable, __file__, renderer], capture_output=True, text=True)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    return json.loads(lines[-1]) if lines else {"error": proc.stderr.strip()[-200:]}


def run() -> list[dict]:
    tiny, egl = _measure("tiny"), _measure("egl")
    if "error" in egl or "error" in tiny:
        return [{"name": "EGL renderer trial", "ratio": 0.0, "goal": None,
                 "detail": egl.get("error") or tiny.get("error")}]
    return [{
        "name": "a 320x240 picture: PyBullet's EGL plugin (Mesa, no GPU) vs TinyRenderer",
        "ratio": egl["ms"] / tiny["ms"],
        "goal": None,
        "detail": f"EGL {egl['ms']:.1f} ms, TinyRenderer {tiny['ms']:.1f} ms (a trial: below 1x EGL would pay)",
    }]


if __name__ == "__main__":
    if len(sys.argv) > 1:
        print(json.dumps(_one(sys.argv[1])))
    else:
        for row in run():
            print(f"{row['name']}: {row['ratio']:.2f}x  {row['detail']}")
