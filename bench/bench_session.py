"""A session's edit command answers at once: `btuf session` runs each line in its own process.

Goal: an edit line in a started session (``add-action Wait`` on a tree of 10 or more actions, through the
tree file, its history and its lock, exactly what the session does per line) answers in
< 20 ms. Measured as a ratio to the same edit as a one-shot ``btuf add-action`` subprocess
(the baseline every Makefile pays), interleaved, median of N rounds; goal <= 0.25x.
"""

from __future__ import annotations

import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import redirect_stdout
from pathlib import Path

ROUNDS = int(os.environ.get("BTUF_BENCH_ROUNDS", "21"))
GOAL = 0.25


def run() -> list[dict]:
    from btuf_cli.cli import run as cli
    from btuf_cli.commands.session import argv_for

    btuf = str(Path(sys.executable).with_name("btuf"))
    with tempfile.TemporaryDirectory(prefix="btuf-bench-session-") as folder:
        tree = os.path.join(folder, "t.toml")
        one = os.path.join(folder, "u.toml")
        for path in (tree, one):
            subprocess.run([btuf, "new", path], check=True, stdout=subprocess.DEVNULL)
            for _ in range(10):
                subprocess.run([btuf, "--no-plugins", "add-action", path, "Wait"], check=True,
                               stdout=subprocess.DEVNULL)
        line = "add-action Wait -p ticks=2"
        with redirect_stdout(io.StringIO()):
            cli(["--no-plugins", *argv_for(line, tree, "w.json", False, [])])  # the session has started
        session, one_shot = [], []
        for _ in range(ROUNDS):
            start = time.perf_counter()
            with redirect_stdout(io.StringIO()):
                code = cli(["--no-plugins", *argv_for(line, tree, "w.json", False, [])])
            session.append(time.perf_counter() - start)
            assert code == 0
            start = time.perf_counter()
            subprocess.run([btuf, "--no-plugins", "add-action", one, "Wait", "-p", "ticks=2"], check=True,
                           stdout=subprocess.DEVNULL)
            one_shot.append(time.perf_counter() - start)
    s, o = statistics.median(session), statistics.median(one_shot)
    return [{"name": "session edit line vs one-shot btuf add-action", "ratio": s / o, "goal": GOAL,
             "detail": f"session {s * 1e3:.1f} ms, one-shot {o * 1e3:.1f} ms; median of {ROUNDS}"}]


if __name__ == "__main__":
    for row in run():
        print(f"{row['name']}: {row['ratio']:.3f}x (goal <= {row['goal']}x)  {row['detail']}")
