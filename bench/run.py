"""btuf's benchmark runner: ``python bench/run.py [NAME ...]``.

Each ``bench/bench_<name>.py`` defines ``run() -> list[dict]``; every dict is one
measured goal with keys ``name``, ``ratio`` (measured against a baseline run in
the same process or command), ``goal`` (the ratio not to exceed, or to reach when
``higher_is_better``), and ``detail`` (the raw numbers). Exit status 1 when a goal
is missed, so CI or a Makefile can use it.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

# Measure btuf as users run it: with Python's bytecode cache. An environment that sets
# PYTHONDONTWRITEBYTECODE recompiles every module on every start (about +15 ms a command).
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)


def load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def met(result: dict) -> bool:
    if result["goal"] is None:  # a trial that informs a choice, with nothing to meet
        return True
    if result.get("higher_is_better"):
        return result["ratio"] >= result["goal"]
    return result["ratio"] <= result["goal"]


def main(argv: list[str]) -> int:
    wanted = set(argv)
    scripts = sorted(HERE.glob("bench_*.py"))
    failed = 0
    for script in scripts:
        short = script.stem.removeprefix("bench_")
        if wanted and short not in wanted:
            continue
        for result in load(script).run():
            ok = met(result)
            failed += not ok
            sign = ">=" if result.get("higher_is_better") else "<="
            goal = "a trial" if result["goal"] is None else f"goal {sign} {result['goal']}x"
            print(
                f"{'ok  ' if ok else 'MISS'} {result['name']}: {result['ratio']:.2f}x "
                f"({goal})  {result.get('detail', '')}",
                flush=True,
            )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
