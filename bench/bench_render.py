"""Benchmark: ``btuf render`` of a 1,000-node tree to SVG against Graphviz's ``dot``
rendering the same DOT text alone (goal: within 1.5×).

Both are timed as subprocesses in rounds: each round runs one right after the other
(in alternating order) and gives one ratio; the result is the median of the rounds'
ratios, which holds up on a machine whose speed drifts. The ratio is what a user
pays on top of Graphviz: Python's and btuf's start-up, reading the TOML tree, writing
the DOT text (while dot starts and parses) and the atomic file replacement.

``build_tree(n, seed)`` makes a realistic deterministic tree of about ``n`` nodes
(guided skeleton, goal conditions, actions, chained branches nested by --replace,
parallel and decorator nodes, attached branches) through btuf's pure edit functions;
the tests use it too.
"""

from __future__ import annotations

import os
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

SKILLS = (
    "FreeArmFromUnderneathTable",
    "ReachObjectWithArm",
    "GraspObjectWithGripper",
    "LiftObjectFromTableWithArm",
    "PlaceObjectOnTable",
    "PlaceObjectFurtherAwayOnTable",
    "InspectObjectWhileLiftedFromTable",
    "RemoveObstacleWithGripper",
)
CONDITIONS = (
    "ObstacleRemoved",
    "ObjectReachedWithArm",
    "ObjectInspectedWhileLiftedFromTable",
    "ObjectGraspedWithGripper",
    "ObjectPlacedOnTable",
    "ArmBlockedByTable",
)


def build_tree(n: int, seed: int = 0, name: str = "big"):
    """A deterministic guided tree with at least ``n`` nodes."""
    from btuf_cli.document import edits

    rng = random.Random(seed)
    tree = edits.new_guided(name)
    other = edits.new_guided("alternative")
    other, _ = edits.add_leaf(other, "condition", "ObjectPlacedOnTable")
    other, _ = edits.add_leaf(other, "action", "PlaceObjectFurtherAwayOnTable")
    other, _ = edits.chain(other, "ObjectGraspedWithGripper", [("GraspObjectWithGripper", {})])
    while len(tree.nodes) < n:
        nodes = tree.nodes.values()
        lists = ["S1"] + [x.id for x in nodes if x.role == "actions" and x.id != "S1" and x.kind == "sequence"]
        lists += [x.id for x in nodes if x.role is None and x.kind in ("sequence", "fallback", "parallel")]
        lists += [x.id for x in nodes if x.kind == "decorator" and not x.children]
        actions = [x.id for x in nodes if x.kind == "action" and x.role is None]
        roll = rng.random()
        skill = rng.choice(SKILLS)
        cond = rng.choice(CONDITIONS)
        if roll < 0.05:
            tree, _ = edits.add_leaf(tree, "condition", cond)
        elif roll < 0.40:
            params = {"speed": 0.5} if rng.random() < 0.1 else {}
            tree, _ = edits.add_leaf(tree, "action", skill, params, into=rng.choice(lists))
        elif roll < 0.62:
            steps = [(rng.choice(SKILLS), {}) for _ in range(rng.randint(1, 3))]
            tree, _ = edits.chain(tree, cond, steps, into=rng.choice(lists))
        elif roll < 0.72 and actions:
            steps = [(rng.choice(SKILLS), {}) for _ in range(rng.randint(1, 2))]
            tree, _ = edits.chain(tree, cond, steps, replace_target=rng.choice(actions))
        elif roll < 0.84:
            kind = rng.choice(("sequence", "fallback"))
            tree, _ = edits.add_node(tree, kind, into=rng.choice(lists))
        elif roll < 0.90:
            tree, _ = edits.add_node(tree, "parallel", into=rng.choice(lists), policy=rng.choice(("all", "one", 2)))
        elif roll < 0.95:
            if rng.random() < 0.5:
                tree, _ = edits.add_node(tree, "inverter", into=rng.choice(lists))
            else:
                tree, _ = edits.add_node(tree, "retry", into=rng.choice(lists), params={"count": 3})
        elif roll < 0.97:
            tree, _ = edits.attach(tree, other, f"alternative{len(tree.nodes)}", "alternative.toml")
    return tree


def run(nodes: int = 1000, rounds: int = 15) -> list[dict]:
    from btuf_cli.pictures import render
    from btuf_cli.document import store

    dot = shutil.which("dot")
    if dot is None:
        return [{"name": "render 1,000-node SVG vs dot alone", "ratio": float("inf"), "goal": 1.5,
                 "detail": "Graphviz's dot is not installed: apt-get install graphviz / brew install graphviz"}]
    btuf = shutil.which("btuf", path=str(Path(sys.executable).parent)) or shutil.which("btuf")
    tree = build_tree(nodes, seed=1)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        tree_path = folder / "big.toml"
        store.write_atomic(tree_path, store.dumps(tree))
        dot_path = folder / "big.dot"
        dot_path.write_text(render.to_dot(store.load(tree_path)), encoding="utf-8")
        env = dict(os.environ)
        env.pop("BTUF_RENDER", None)
        commands = {
            "btuf": [btuf, "render", str(tree_path), "-o", str(folder / "btuf.svg")],
            "dot": [dot, "-Tsvg", str(dot_path), "-o", str(folder / "dot.svg")],
            # not part of the ratio: btuf's start-up alone, the floor of any btuf command
            "startup": [btuf, "--version"],
        }

        def timed(key: str) -> float:
            start = time.perf_counter()
            subprocess.run(commands[key], check=True, env=env, capture_output=True)
            return time.perf_counter() - start

        for key in commands:  # warm-up: page cache, font cache, btuf's cache
            timed(key)
        times: dict[str, list[float]] = {k: [] for k in commands}
        ratios = []
        for number in range(rounds):
            order = ("btuf", "dot") if number % 2 == 0 else ("dot", "btuf")
            pair = {key: timed(key) for key in order}
            ratios.append(pair["btuf"] / pair["dot"])
            for key, value in pair.items():
                times[key].append(value)
            times["startup"].append(timed("startup"))
        same = (folder / "btuf.svg").read_bytes() == (folder / "dot.svg").read_bytes()
    b, d = statistics.median(times["btuf"]), statistics.median(times["dot"])
    start = statistics.median(times["startup"])
    return [{
        "name": f"render {len(tree.nodes):,}-node SVG vs dot alone",
        "ratio": statistics.median(ratios),
        "goal": 1.5,
        "detail": f"btuf render {b * 1000:.0f} ms, dot -Tsvg {d * 1000:.0f} ms; btuf --version "
                  f"(its start-up alone, the floor) {start * 1000:.0f} ms; rounds' ratios "
                  f"{min(ratios):.2f}-{max(ratios):.2f} (medians of {rounds} paired rounds; identical SVG: {same})",
    }]


if __name__ == "__main__":
    for result in run():
        print(result)
