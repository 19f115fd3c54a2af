"""Export and import must cost about what an edit costs.

Goal: ``btuf export`` of a 1,000-node tree to BT.CPP XML,
and ``btuf import`` of that XML back to a tree, each within 1.5x ``btuf add-action`` on the
same tree. Measured interleaved in one run (edit, export, import, one round after another),
median of N rounds, through real subprocesses of this interpreter.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_edit import time_command  # bench/ is on sys.path: bench/run.py runs from there

ROUNDS = int(os.environ.get("BTUF_BENCH_ROUNDS", "21"))


def _tree_text(nodes: int) -> str:
    """A guided tree of ``nodes`` nodes: a goal condition, chained branches and actions with parameters."""
    from btuf_cli.document import edits, store

    tree = edits.new_guided("bench")
    tree, _ = edits.add_leaf(tree, "condition", "FactHolds")
    i = 0
    while len(tree.nodes) + 4 <= nodes:
        tree, _ = edits.chain(tree, "FactHolds", [("SetFact", {"ticks": i % 3})])
        i += 1
    while len(tree.nodes) < nodes:
        tree, _ = edits.add_leaf(tree, "action", "Wait", {"ticks": i % 5})
    return store.dumps(tree)


def run() -> list[dict]:
    btuf = str(Path(sys.executable).with_name("btuf"))
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        os.environ.setdefault("BTUF_CACHE_DIR", str(folder / "cache"))
        text = _tree_text(1000)
        (folder / "big.toml").write_text(text)
        subprocess.run([btuf, "export", "big.toml", "-o", "big.xml"], cwd=folder, check=True)

        def restore():
            (folder / "big.toml").write_text(text)
            (folder / ".big.toml.history").unlink(missing_ok=True)

        cases = {
            "edit": ([btuf, "add-action", "big.toml", "Wait"], restore),
            "export": ([btuf, "export", "big.toml", "-o", "out.xml"], restore),
            "import": ([btuf, "import", "big.xml", "-o", "in.toml", "--force"], None),
        }
        for cmd, before in cases.values():  # warm caches (registry cache, page cache)
            time_command(cmd, folder, before)
        times = {name: [] for name in cases}
        for _ in range(ROUNDS):
            for name, (cmd, before) in cases.items():
                times[name].append(time_command(cmd, folder, before))
    med = {name: statistics.median(values) for name, values in times.items()}
    ms = ", ".join(f"{name} {value * 1000:.1f} ms" for name, value in med.items())
    return [
        {"name": "export (1,000 nodes) vs edit (1,000 nodes)", "ratio": med["export"] / med["edit"], "goal": 1.5,
         "detail": ms},
        {"name": "import (1,000 nodes) vs edit (1,000 nodes)", "ratio": med["import"] / med["edit"], "goal": 1.5,
         "detail": ""},
    ]


if __name__ == "__main__":
    for result in run():
        print(result)
