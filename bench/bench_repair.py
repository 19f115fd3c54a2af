"""btuf repair: the thesis's subtasks and the fault set, in real headless PyBullet.

Rows, each a ratio measured in this command:

- each subtask's repair (10 episodes a candidate, ``--jobs 2``: subtasks 1 and 2 on
  their scenes, subtask 3 with ``--repeat 2``): its wall time over the 2 minutes it may
  take (goal <= 1), and its kept edits (goal <= 1: one each);
- the search's own overhead: the repair's wall time outside its episodes (gathering
  candidates, the check, scratch copies, edits) over its whole wall time, all repairs
  of this run together (goal <= 5%);
- the fault set (tests/mutants.py) on ``pick_place_obstacle`` with
  ``--vary obstacle.probability=0.5``: the share of the mutants that needed repair
  which reached the target (goal >= 90%), the mean kept edits of those repaired (goal <=
  1.5), and the repairs that lowered a goal rate on fresh seeds (goal: none).

It prints a table per tree and operator: mutants, those that needed repair, repaired,
mean kept edits, mean episodes, mean wall time. The fault set takes about a minute a
mutant on two cores; ``--subset N`` runs N of them (drawn from ``--seed``, every tree's
operators in turn), and the output says how many ran.

``python bench/run.py repair`` or ``python bench/bench_repair.py [--subset N] [--no-subtasks]``.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
LIMIT = 120.0  # seconds a subtask's repair may take
SUBTASKS = {"subtask1": ("--scene", "pick_place"), "subtask2": ("--scene", "pick_place_obstacle"),
            "subtask3": ("--scene", "pick_place", "--repeat", "2")}


def _btuf() -> str:
    candidate = Path(sys.executable).with_name("btuf")
    return str(candidate) if candidate.exists() else "btuf"


def repair(folder: Path, tree: str, *options: str) -> dict:
    """One `btuf repair TREE … --episodes 10 --jobs 2 --json` in ``folder``: its report."""
    proc = subprocess.run([_btuf(), "repair", tree, *options, "--episodes", "10", "--jobs", "2", "--json"],
                          cwd=folder, capture_output=True, text=True)
    assert proc.returncode in (0, 1), proc.stderr
    return json.loads(proc.stdout)


def subtasks(folder: Path) -> dict:
    shutil.copy(ROOT / "trees" / "Makefile", folder / "Makefile")
    subprocess.run(["make", "-s", f"BTUF={_btuf()}", *(f"{name}.toml" for name in SUBTASKS)], cwd=folder,
                   check=True, capture_output=True)
    return {name: repair(folder, f"{name}.toml", *options) for name, options in SUBTASKS.items()}


def fault_set(folder: Path, subset: int | None, seed: int, log=None, offset: int = 0) -> list[tuple]:
    """The mutants' repairs; with ``subset``, that many, after the first ``offset`` of the
    stratified draw (so that two runs with offsets 0 and N cover disjoint mutants)."""
    import mutants

    bases = mutants.build_bases(folder)
    chosen = mutants.mutants(bases, seed)
    if subset is not None or offset:
        drawn = stratified(chosen, len(chosen), seed)[offset:]
        chosen = sorted(drawn[:subset], key=chosen.index)
    out = []
    for mutant in chosen:
        path = mutant.build(folder, bases)
        report = repair(folder, path.name, *mutants.SCENE)
        out.append((mutant, report))
        if log is not None:
            print(json.dumps({"mutant": mutant.name, **report}), file=log, flush=True)
    return out


def stratified(chosen: list, count: int, seed: int) -> list:
    """``count`` mutants drawn from ``seed``, taking each tree's operators in turn, so that
    a subset still holds every kind of fault."""
    groups = defaultdict(list)
    for mutant in chosen:
        groups[(mutant.base, mutant.operator)].append(mutant)
    rng = random.Random(seed)
    for members in groups.values():
        rng.shuffle(members)
    picked, turn = [], 0
    while len(picked) < count:
        for members in groups.values():
            if turn < len(members) and len(picked) < count:
                picked.append(members[turn])
        turn += 1
    return picked


def table(results: list[tuple]) -> list[str]:
    groups = defaultdict(list)
    for mutant, report in results:
        groups[(mutant.base, mutant.operator)].append(report)
        groups[("all", "")].append(report)
    lines = [f"{'tree':7} {'operator':16} {'mutants':>7} {'needed':>6} {'repaired':>8} {'kept':>5} "
             f"{'episodes':>8} {'wall s':>7}"]
    for (base, operator), reports in sorted(groups.items(), key=lambda item: item[0] == ("all", "")):
        needed = [r for r in reports if r["before"]["goal_rate"] < r["target"]]
        fixed = [r for r in needed if r["reached"]]
        mean = lambda values: sum(values) / len(values) if values else float("nan")  # noqa: E731
        lines.append(f"{base:7} {operator:16} {len(reports):7} {len(needed):6} {len(fixed):8} "
                     f"{mean([r['kept'] for r in fixed]):5.2f} {mean([r['episodes_spent'] for r in needed]):8.1f} "
                     f"{mean([r['wall_time'] for r in needed]):7.1f}")
    return lines


def lowered(report: dict) -> bool:
    """Whether a kept edit did worse than the tree on its fresh seeds (it never may)."""
    return any(s["fresh_after"]["successes"] <= s["fresh_before"]["successes"] for s in report["steps"])


def run(subset: int | None = None, seed: int = 0, with_subtasks: bool = True, log=None, with_faults: bool = True,
        offset: int = 0) -> list[dict]:
    rows, reports = [], []
    load = "load average %.1f %.1f %.1f" % os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="btuf-bench-repair-") as folder:
        os.environ.setdefault("BTUF_CACHE_DIR", os.path.join(folder, "cache"))
        if with_subtasks:
            for name, report in subtasks(Path(folder)).items():
                reports.append(report)
                if log is not None:
                    print(json.dumps({"subtask": name, **report}), file=log, flush=True)
                rows.append({"name": f"{name} repair wall time over {LIMIT:.0f} s", "ratio": report["wall_time"] / LIMIT,
                             "goal": 1.0, "detail": f"{report['wall_time']:.1f} s, {report['episodes_spent']} "
                                                    f"episodes, {report['kept']} kept: "
                                                    + "; ".join(s["command"] for s in report["steps"])})
                rows.append({"name": f"{name} kept edits", "ratio": report["kept"] if report["reached"] else 99,
                             "goal": 1.0, "detail": f"goal rate {report['before']['goal_rate']:.0%} -> "
                                                    f"{report['after']['goal_rate']:.0%}"})
        results = fault_set(Path(folder), subset, seed, log, offset) if with_faults else []
    reports += [r for _, r in results]
    if not with_faults:
        return _overhead(rows, reports, load)
    for line in table(results):
        print(line, file=sys.stderr)
    needed = [r for _, r in results if r["before"]["goal_rate"] < r["target"]]
    fixed = [r for r in needed if r["reached"]]
    ran = f"{len(results)} mutants" + (f" (a subset drawn from seed {seed}, after {offset})" if subset is not None
                                       or offset else "")
    rows.append({"name": "fault set: share of the mutants needing repair that were repaired",
                 "ratio": len(fixed) / max(1, len(needed)), "goal": 0.9, "higher_is_better": True,
                 "detail": f"{len(fixed)} of {len(needed)} needing repair; {ran}"})
    rows.append({"name": "fault set: mean kept edits of a repaired mutant",
                 "ratio": sum(r["kept"] for r in fixed) / max(1, len(fixed)), "goal": 1.5,
                 "detail": f"mean episodes {sum(r['episodes_spent'] for r in needed) / max(1, len(needed)):.1f}, "
                           f"mean wall {sum(r['wall_time'] for r in needed) / max(1, len(needed)):.1f} s"})
    rows.append({"name": "fault set: repairs that lowered a goal rate on fresh seeds",
                 "ratio": sum(lowered(r) for r in reports), "goal": 0.0, "detail": ran})
    return _overhead(rows, reports, load)


def _overhead(rows: list[dict], reports: list[dict], load: str) -> list[dict]:
    wall = sum(r["wall_time"] for r in reports)
    overhead = sum(r["search_overhead"] for r in reports)
    rows.append({"name": "repair: the search's own time over its whole time", "ratio": overhead / max(wall, 1e-9),
                 "goal": 0.05, "detail": f"{overhead:.1f} s of {wall:.1f} s outside the episodes"})
    for row in rows:
        row["detail"] += f"; {load} at the start"
    return rows


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subset", type=int, default=None, help="run this many mutants (drawn from --seed)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--offset", type=int, default=0, help="skip this many mutants of the draw first")
    parser.add_argument("--no-subtasks", action="store_true")
    parser.add_argument("--no-fault-set", action="store_true")
    parser.add_argument("--log", type=Path, default=None, help="append each mutant's report here (JSON Lines)")
    options = parser.parse_args()
    with open(options.log, "a") if options.log else open(os.devnull, "w") as log:
        for row in run(options.subset, options.seed, not options.no_subtasks, log, not options.no_fault_set,
                       options.offset):
            print(f"{row['name']}: {row['ratio']:.3f}x (goal {'>=' if row.get('higher_is_better') else '<='} "
                  f"{row['goal']})  {row['detail']}", flush=True)
