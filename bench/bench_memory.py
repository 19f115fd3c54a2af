"""Peak memory against the number of episodes: flat, because episodes are made one by
one and reports keep running totals (``running/tally.py``, ``sweeps/report.py``).

Rows, each the peak resident memory (``ru_maxrss`` of the command, from ``os.wait4``) of
a whole command over that of the same command with fewer episodes, in this run:

- ``btuf sweep --simulator null --episodes N`` (``--jobs 1``: every episode in the
  command's own process), N = 10³, 10⁴, 10⁵: 10⁴ and 10⁵ against 10³; goal <= 1.1x.
- ``btuf run --simulator null --episodes N --json``, N = 10⁴ and 10⁵: ``--json`` lists
  the first 10,000 episodes one by one, so 10⁵ against 10⁴; goal <= 1.1x.

The results file goes to /dev/shm where there is one (its fsync per episode is then
free, and the rows measure memory, not the disk). A null-world episode takes about
2-3 ms here, so 10⁵ episodes take minutes; 10⁶ (``--most 1000000``) about ten times that.

``python bench/run.py memory`` or ``python bench/bench_memory.py [--most 100000]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GOAL = 1.1


def _btuf() -> str:
    candidate = Path(sys.executable).with_name("btuf")
    return str(candidate) if candidate.exists() else "btuf"


def _peak(folder: Path, *args) -> tuple[float, float]:
    """(peak resident memory in MiB, wall seconds) of one btuf command in ``folder``."""
    start = time.perf_counter()
    proc = subprocess.Popen([_btuf(), *map(str, args)], cwd=folder, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    assert proc.returncode in (0, 1), (args, proc.returncode)
    return usage.ru_maxrss / 1024, time.perf_counter() - start  # Linux: KiB


def _folder() -> tempfile.TemporaryDirectory:
    shm = Path("/dev/shm")
    return tempfile.TemporaryDirectory(prefix="btuf-bench-memory-", dir=shm if shm.is_dir() else None)


def run(most: int = 100_000) -> list[dict]:
    rows = []
    with _folder() as name:
        folder = Path(name)
        os.environ.setdefault("BTUF_CACHE_DIR", str(folder / "cache"))
        for args in (("new", "t.toml"), ("add-action", "t.toml", "Idler")):
            subprocess.run([_btuf(), *args], cwd=folder, check=True, capture_output=True)
        counts = [n for n in (1_000, 10_000, 100_000, 1_000_000) if n <= most]
        sweeps = {n: _peak(folder, "sweep", "t.toml", "--simulator", "null", "--episodes", n, "-o", f"s{n}.json")
                  for n in counts}
        base, base_time = sweeps[counts[0]]
        for n in counts[1:]:
            peak, took = sweeps[n]
            rows.append({"name": f"sweep peak memory, {n} vs {counts[0]} episodes (null world)",
                         "ratio": peak / base, "goal": GOAL,
                         "detail": f"{peak:.1f} MiB in {took:.0f} s vs {base:.1f} MiB in {base_time:.0f} s"})
        listed = [n for n in (10_000, most) if n >= 10_000]
        if len(listed) == 2 and listed[1] > listed[0]:
            (low, low_time), (high, high_time) = (
                _peak(folder, "run", "t.toml", "--simulator", "null", "--episodes", n, "--json") for n in listed)
            rows.append({"name": f"run --json peak memory, {listed[1]} vs {listed[0]} episodes (null world)",
                         "ratio": high / low, "goal": GOAL,
                         "detail": f"{high:.1f} MiB in {high_time:.0f} s vs {low:.1f} MiB in {low_time:.0f} s"})
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--most", type=int, default=100_000, help="the largest episode count (10**3 .. 10**6)")
    options = parser.parse_args()
    for row in run(options.most):
        print(f"{row['name']}: {row['ratio']:.2f}x (goal <= {row['goal']}x)  {row['detail']}")
