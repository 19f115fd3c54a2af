"""btuf sweep: how it scales and what it costs beyond the episodes themselves.

Rows, each a ratio of two runs in this command, on the thesis's phase-3 tree (built
here with btuf's edit commands) in ``pick_place_obstacle``, 20 episodes:

- ``--jobs 2`` speed-up: wall time of ``btuf sweep --jobs 1`` over ``--jobs 2`` (whole
  commands, start-up included); goal >= 1.8x on two idle cores.
- Ray speed-up (when Ray is installed): ``--jobs 1`` over ``--executor ray --jobs 2``
  (a local cluster started by the command); goal >= 1.6x.
- per-episode overhead: the sweep in this process (``--jobs 1``: variation, the results
  file synced per episode, progress) against the same episodes run bare through btuf's
  episode code in one world (``episodes.worker_episode``), both for 20 and for 5
  episodes: the marginal cost of one more episode swept, over one more bare episode,
  minus one; goal <= 5%. These two rows count this process's CPU time (both run here,
  in one thread), which other users of the machine disturb far less than wall time.
  One episode of each runs first, so that imports are paid before any timing.
  What a sweep costs once (registry, checks, the report, the
  picture and matplotlib's import) is the second row, in episodes.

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


def _in_process(tree: Path, episodes: int) -> float:
    from btuf_cli import cli

    t0 = time.process_time()
    with contextlib.redirect_stderr(io.StringIO()):
        code = cli.run(_sweep_args(tree, f"inproc{episodes}", episodes))
    assert code == 0, code
    return time.process_time() - t0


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
        few = max(1, episodes // 4)
        _bare(tree, 1), _in_process(tree, 1)  # imports (matplotlib, PyBullet) paid before timing
        bare_few, swept_few = _bare(tree, few), _in_process(tree, few)
        bare, swept = _bare(tree, episodes), _in_process(tree, episodes)
        per = (bare - bare_few) / (episodes - few)
        per_swept = (swept - swept_few) / (episodes - few)
        fixed = swept - bare - (per_swept - per) * episodes
        rows.append({"name": "sweep overhead per episode", "ratio": per_swept / per - 1, "goal": 0.05,
                     "detail": f"an episode {per * 1000:.0f} ms bare, {per_swept * 1000:.0f} ms swept "
                               f"({few} and {episodes} episodes: bare {bare_few:.2f}/{bare:.2f} s, swept "
                               f"{swept_few:.2f}/{swept:.2f} s)"})
        rows.append({"name": "sweep cost once, in episodes", "ratio": fixed / per, "goal": 2.0,
                     "detail": f"{fixed:.2f} s CPU: registry, checks, report, picture"})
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
