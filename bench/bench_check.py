"""Benchmark: ``btuf check`` of a 1,000-node tree against a btuf edit of the same tree
(``btuf add-action``, the file restored before each), goal: within 2×.

The tree is the one the check works hardest on: a correct one, so that facts flow
through all of it - the pick-inspect-place pipeline of the PyBullet world over and over,
most steps backward-chained on what they achieve (each branch re-checked before every
later action's second tick), without a goal condition (which would end the tree after
the first round).
Both run as subprocesses in rounds, one right after the other (in alternating order);
each round gives one ratio and the result is their median, which holds up on a machine
whose speed drifts.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def pipeline_tree(nodes: int):
    """A guided tree of about ``nodes`` nodes: rounds of the pipeline, chained where it can be."""
    from btuf_cli.document import edits

    tree = edits.new_guided("pipeline")
    tree, _ = edits.add_leaf(tree, "action", "FreeArmFromUnderneathTable")
    while len(tree.nodes) < nodes:
        for fact, skill in (("ObstacleRemoved", "RemoveObstacleWithGripper"), ("ObjectReachedWithArm",
                            "ReachObjectWithArm"), ("ObjectGraspedWithGripper", "GraspObjectWithGripper")):
            tree, _ = edits.chain(tree, fact, [(skill, {})])
        for skill in ("LiftObjectFromTableWithArm", "InspectObjectWhileLiftedFromTable", "PlaceObjectOnTable"):
            tree, _ = edits.add_leaf(tree, "action", skill)
    return tree


def run(nodes: int = 1000, rounds: int = 15) -> list[dict]:
    from btuf_cli.document import store

    btuf = shutil.which("btuf", path=str(Path(sys.executable).parent)) or shutil.which("btuf")
    tree = pipeline_tree(nodes)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = folder / "big.toml"
        text = store.dumps(tree)
        env = dict(os.environ, BTUF_CACHE_DIR=str(folder / "cache"))
        env.pop("BTUF_RENDER", None)
        commands = {
            "check": [btuf, "check", str(path)],
            "edit": [btuf, "add-action", str(path), "PlaceObjectOnTable"],
        }

        def timed(key: str) -> tuple[float, int]:
            path.write_text(text, encoding="utf-8")
            (folder / ".big.toml.history").unlink(missing_ok=True)
            start = time.perf_counter()
            proc = subprocess.run(commands[key], env=env, capture_output=True, text=True)
            elapsed = time.perf_counter() - start
            if proc.returncode not in (0, 1):
                raise RuntimeError(f"{key}: {proc.stderr}")
            return elapsed, proc.stderr.count("\n")

        for key in commands:  # warm-up: page cache, the registry and parsed-tree caches
            timed(key)
        times: dict[str, list[float]] = {k: [] for k in commands}
        ratios = []
        for number in range(rounds):
            order = ("check", "edit") if number % 2 == 0 else ("edit", "check")
            pair = {key: timed(key)[0] for key in order}
            ratios.append(pair["check"] / pair["edit"])
            for key, value in pair.items():
                times[key].append(value)
        lines = timed("check")[1]
    c, e = statistics.median(times["check"]), statistics.median(times["edit"])
    return [{
        "name": f"check {len(tree.nodes):,}-node tree vs an edit of it",
        "ratio": statistics.median(ratios),
        "goal": 2,
        "detail": f"btuf check {c * 1000:.0f} ms ({lines - 1} findings), btuf add-action {e * 1000:.0f} ms; rounds' "
                  f"ratios {min(ratios):.2f}-{max(ratios):.2f} (medians of {rounds} paired rounds)",
    }]


if __name__ == "__main__":
    for result in run():
        print(result)
