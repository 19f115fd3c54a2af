"""Edit commands must feel instant in a Makefile.

Goals: ``btuf add-action`` on a 20-node tree within 8x ``python -c pass``; an edit of
a 10,000-node tree within 6x the 20-node edit; ``btuf move`` and ``btuf set`` of a node
cost what ``add-action`` costs on the same tree (within 1.1x), 20 and 10,000 nodes. Also
reported: a trivial Typer app with one command, the floor any Typer CLI pays. All
measured interleaved in one run, median of N rounds, through real subprocesses of this
interpreter; every edit starts from the same file without a history.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROUNDS = int(os.environ.get("BTUF_BENCH_ROUNDS", "21"))
TRIVIAL = "import typer\napp = typer.Typer()\n@app.command()\ndef hello(name: str): pass\napp()\n"


def _tree_text(leaves: int) -> str:
    from btuf_cli.document import edits, store

    tree = edits.new_guided("bench")
    tree, _ = edits.add_leaf(tree, "condition", "FactHolds")
    for i in range(leaves):
        tree, _ = edits.add_leaf(tree, "action", "Wait", {"ticks": i % 5})
    return store.dumps(tree)


def time_command(cmd, cwd, before=None) -> float:
    """Wall seconds of one command (after ``before()``), its output discarded."""
    if before:
        before()
    start = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def run() -> list[dict]:
    btuf = str(Path(sys.executable).with_name("btuf"))
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        os.environ.setdefault("BTUF_CACHE_DIR", str(folder / "cache"))
        small, big = _tree_text(13), _tree_text(9993)  # 20 and 10,000 nodes
        (folder / "trivial.py").write_text(TRIVIAL)

        def restore(name, text):
            return lambda: ((folder / name).write_text(text), (folder / f".{name}.history").unlink(missing_ok=True))

        cases = {
            "python -c pass": ([sys.executable, "-c", "pass"], None),
            "trivial typer app": ([sys.executable, "trivial.py", "x"], None),
            # move: the first action to the end of its list; set: one of its parameters
            "edit 20 nodes": ([btuf, "add-action", "small.toml", "Wait"], restore("small.toml", small)),
            "move 20 nodes": ([btuf, "move", "small.toml", "a1", "--at", "12"], restore("small.toml", small)),
            "set 20 nodes": ([btuf, "set", "small.toml", "a1", "ticks=3"], restore("small.toml", small)),
            "edit 10,000 nodes": ([btuf, "add-action", "big.toml", "Wait"], restore("big.toml", big)),
            "move 10,000 nodes": ([btuf, "move", "big.toml", "a1", "--at", "9992"], restore("big.toml", big)),
            "set 10,000 nodes": ([btuf, "set", "big.toml", "a1", "ticks=3"], restore("big.toml", big)),
        }
        for cmd, before in cases.values():  # warm caches (registry cache, page cache)
            time_command(cmd, folder, before)
        times = {name: [] for name in cases}
        for round_ in range(ROUNDS):  # every other round backwards: no command always runs first
            for name, (cmd, before) in (reversed(cases.items()) if round_ % 2 else cases.items()):
                times[name].append(time_command(cmd, folder, before))
    med = {name: statistics.median(values) for name, values in times.items()}
    ms = ", ".join(f"{name} {value * 1000:.1f} ms" for name, value in med.items())
    return [
        {"name": "edit (20 nodes) vs python -c pass", "ratio": med["edit 20 nodes"] / med["python -c pass"], "goal": 8, "detail": ms},
        {"name": "edit (10,000 nodes) vs edit (20 nodes)", "ratio": med["edit 10,000 nodes"] / med["edit 20 nodes"], "goal": 6, "detail": ""},
        {"name": "trivial typer app vs python -c pass (reference)", "ratio": med["trivial typer app"] / med["python -c pass"], "goal": 8, "detail": ""},
    ] + [
        {"name": f"{what} ({size} nodes) vs add-action on the same tree",
         "ratio": _paired(times[f"{what} {size} nodes"], times[f"edit {size} nodes"]), "goal": 1.1,
         "detail": f"{med[f'{what} {size} nodes'] * 1000:.1f} ms vs {med[f'edit {size} nodes'] * 1000:.1f} ms"}
        for size in ("20", "10,000") for what in ("move", "set")
    ]


def _paired(times: list[float], baseline: list[float]) -> float:
    """The median of the round-by-round ratios: each round runs both back to back, which
    cancels most of the machine's drift."""
    return statistics.median(a / b for a, b in zip(times, baseline))


if __name__ == "__main__":
    for result in run():
        print(result)
