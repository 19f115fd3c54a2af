"""btuf sweep: how it scales and what it costs beyond the episodes themselves.

Rows, each a ratio of two runs in this command, on the thesis's phase-3 tree (built
here with btuf's edit commands) in ``pick_place_obstacle``, 20 episodes:

- ``--jobs 2`` speed-up: wall time of ``btuf sweep --jobs 1`` over ``--jobs 2`` (whole
  commands, start-up included); goal >= 1.8x on two idle cores.
- Ray speed-up (when Ray is installed): ``--jobs 1`` over ``--executor ray --jobs 2``
  (a local cluster started by the command); goal >= 1.6x. And the same with Ray's start
  apart: both commands once more over 2 episodes; the differences are what 18 episodes
  cost, so their ratio is the per-episode throughput, and the rest is Ray's start.
- per-episode overhead: a sweep in this process (``--jobs 1``), timed from inside: the
  time its episode loop spends outside the episodes (drawing the variation, appending
  and syncing the results line, progress) per episode, over the time inside an episode
  (``episodes.worker_episode``, the code every executor runs); goal <= 5%. Both are
  measured in the same run, so the machine's drift cancels. As a cross-check, the same
  episodes run bare (without the sweep around them) give the episode's time once more.
- what a sweep costs once (registry, checks, the report, the picture), in episodes.

Every row prints the load average: on a machine others use, the speed-ups mean little.

``python bench/run.py sweep`` or ``python bench/bench_sweep.py [--episodes 20]``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
EPISODES = 20
FEW = 2  # episodes of the short runs that measure start-up (one per worker)


def _btuf() -> str:
    candidate = Path(sys.executable).with_name("btuf")
    return str(candidate) if candidate.exists() else "btuf"


def _tree(folder: Path) -> Path:
    from sweepkit import build_trees

    return build_trees(folder)[1]


def _sweep_args(tree: Path, name: str, episodes: int, *extra) -> list[str]:
    return ["sweep", str(tree), "--scene", "pick_place_obstacle", "--episodes", str(episodes),
            "-o", str(tree.parent / f"{name}.json"), *extra]


def _timed_command(tree, name, episodes, *extra) -> float:
    t0 = time.perf_counter()
    subprocess.run([_btuf(), *_sweep_args(tree, name, episodes, *extra)], check=True, cwd=tree.parent,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def _bare(tree: Path, episodes: int) -> float:
    """The same episodes through btuf's episode code, in one world, with nothing around them."""
    from dataclasses import asdict
    import threading

    from btuf_cli.document import store
    from btuf_cli.plugins.registry import load_registry
    from btuf_cli.running import episodes as runner
    from btuf_cli.running.episodes import Spec, resolve_scene

    registry = load_registry()
    _, scene = resolve_scene(registry, "pybullet", "pick_place_obstacle")
    spec = Spec(tree_text=store.read_text(tree), tree_where=str(tree), simulator="pybullet", scene=scene,
                timeout=600.0)
    t0 = time.process_time()
    runner.worker_init([asdict(spec)], threading.Event())
    try:
        for e in range(episodes):
            runner.worker_episode((0, e, e, None))
    finally:
        runner.worker_close()
    return time.process_time() - t0


def _in_process(tree: Path, episodes: int) -> tuple[float, float, float]:
    """(whole command, the episode loop, inside the episodes) in seconds, for one sweep here."""
    from btuf_cli import cli
    from btuf_cli.running import episodes as runner
    from btuf_cli.sweeps import executor

    inside = [0.0]
    loop = [0.0]
    episode, run_loop = runner.worker_episode, executor.run

    def timed_episode(task):
        t = time.perf_counter()
        try:
            return episode(task)
        finally:
            inside[0] += time.perf_counter() - t

    def timed_loop(*args, **kwargs):
        t = time.perf_counter()
        try:
            return run_loop(*args, **kwargs)
        finally:
            loop[0] += time.perf_counter() - t

    runner.worker_episode, executor.run = timed_episode, timed_loop
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            code = cli.run(_sweep_args(tree, f"inproc{episodes}", episodes))
    finally:
        runner.worker_episode, executor.run = episode, run_loop
    assert code == 0, code
    return time.perf_counter() - t0, loop[0], inside[0]


def run(episodes: int = EPISODES, speedups: bool = True) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="btuf-bench-sweep-") as folder:
        os.environ.setdefault("BTUF_CACHE_DIR", os.path.join(folder, "cache"))
        tree = _tree(Path(folder))
        if speedups:
            one = _timed_command(tree, "one", episodes, "--jobs", "1")
            two = _timed_command(tree, "two", episodes, "--jobs", "2")
            rows.append({"name": f"sweep --jobs 2 vs --jobs 1 ({episodes} episodes)", "ratio": one / two,
                         "goal": 1.8, "higher_is_better": True,
                         "detail": f"--jobs 1 {one:.1f} s, --jobs 2 {two:.1f} s wall"})
        if speedups and importlib.util.find_spec("ray") is not None:
            ray = _timed_command(tree, "ray", episodes, "--executor", "ray", "--jobs", "2")
            rows.append({"name": f"sweep --executor ray --jobs 2 vs --jobs 1 ({episodes} episodes)",
                         "ratio": one / ray, "goal": 1.6, "higher_is_better": True,
                         "detail": f"--jobs 1 {one:.1f} s, ray {ray:.1f} s wall (local cluster start included)"})
            # Start-up apart: the same commands over FEW episodes; the difference is what the
            # other episodes cost, so the ratio of the differences is the episodes' throughput.
            ray_few = _timed_command(tree, "ray-few", FEW, "--executor", "ray", "--jobs", "2")
            one_few = _timed_command(tree, "one-few", FEW, "--jobs", "1")
            more = episodes - FEW
            per_one, per_ray = (one - one_few) / more, (ray - ray_few) / more
            start = ray_few - FEW / 2 * per_ray  # one episode per worker
            rows.append({"name": f"sweep --executor ray --jobs 2 vs --jobs 1, per episode, Ray's start apart",
                         "ratio": per_one / per_ray, "goal": 1.6, "higher_is_better": True,
                         "detail": f"{per_one:.2f} s vs {per_ray:.2f} s an episode (from {FEW} and {episodes} "
                                   f"episodes); Ray's start and its workers' first world: {start:.1f} s once"})
        _in_process(tree, 1)  # imports (matplotlib, PyBullet) paid before timing
        whole, loop, inside = _in_process(tree, episodes)
        per = inside / episodes
        extra = (loop - inside) / episodes
        bare = _bare(tree, episodes) / episodes
        rows.append({"name": "sweep overhead per episode", "ratio": extra / per, "goal": 0.05,
                     "detail": f"{extra * 1000:.1f} ms around each episode of {per * 1000:.0f} ms "
                               f"(the same episodes bare: {bare * 1000:.0f} ms CPU)"})
        fixed = whole - loop
        rows.append({"name": "sweep cost once, in episodes", "ratio": fixed / per, "goal": 2.0,
                     "detail": f"{fixed:.2f} s: registry, checks, report, picture"})
        load = "load average %.1f %.1f %.1f" % os.getloadavg()
        for row in rows:
            row["detail"] += f"; {load}"
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=EPISODES)
    parser.add_argument("--overhead-only", action="store_true", help="skip the speed-up rows")
    options = parser.parse_args()
    for row in run(options.episodes, not options.overhead_only):
        print(f"{row['name']}: {row['ratio']:.3f}x (goal {'>=' if row.get('higher_is_better') else '<='} "
              f"{row['goal']})  {row['detail']}")
