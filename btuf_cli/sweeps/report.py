"""A sweep's report from its results: success rate per tree with a 95% Wilson interval,
per grid cell, the most common failure, mean ticks and simulated time, and the paired
comparison of every two trees over the same episodes. Running totals: a record is added
as it comes and never kept, so a sweep of 10⁶ episodes reports in the memory of 10³."""

from __future__ import annotations

import math
from collections import Counter

from btuf_cli.running.tally import ExactSum

Z95 = 1.959963984540054  # the normal quantile of a two-sided 95% interval


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a success rate: honest near 0% and 100%, unlike p ± z·se."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


class Group:
    """Running totals of a group of episodes of one tree (a tree, or a tree in a grid cell)."""

    def __init__(self):
        self.n = self.ok = self.ticks = 0
        self.sim_time = ExactSum()
        # node: [failures, first position]; (node, reason): [failures, first position]. The
        # first position breaks ties as the episode that comes first in (cell, episode) order.
        self.nodes: dict = {}
        self.reasons: dict = {}

    def add(self, record: dict, position: tuple) -> None:
        self.n += 1
        self.ticks += record["ticks"]
        self.sim_time.add(record["sim_time"])
        if record["result"] == "SUCCESS":
            self.ok += 1
            return
        node = record.get("failed_node")
        for table, key in ((self.nodes, node), (self.reasons, (node, record.get("reason")))):
            seen = table.setdefault(key, [0, position])
            seen[0] += 1
            seen[1] = min(seen[1], position)

    def common_failure(self) -> dict | None:
        """The node that fails most often, with its most frequent reason."""
        if not self.nodes:
            return None
        node = min(self.nodes, key=lambda key: (-self.nodes[key][0], self.nodes[key][1]))
        ofnode = [key for key in self.reasons if key[0] == node]
        reason = min(ofnode, key=lambda key: (-self.reasons[key][0], self.reasons[key][1]))[1]
        return {"node": node, "reason": reason, "count": self.nodes[node][0]}

    def stats(self) -> dict:
        """What the group says."""
        n, ok = self.n, self.ok
        low, high = wilson(ok, n)
        return {
            "episodes": n,
            "successes": ok,
            "success_rate": round(ok / n, 6) if n else None,
            "ci95": [round(low, 6), round(high, 6)],
            "mean_ticks": round(self.ticks / n, 3) if n else None,
            "mean_sim_time": round(float(self.sim_time) / n, 6) if n else None,
            "common_failure": self.common_failure(),
        }


class Pairs:
    """Two trees on the episodes both finished: which succeeded where. An episode is held
    only until every tree has finished it."""

    def __init__(self, trees: int):
        self.trees = trees
        self.waiting: dict = {}  # (cell, episode): {tree: succeeded}
        self.counts = {(a, b): Counter() for a in range(trees) for b in range(a + 1, trees)}

    def add(self, record: dict) -> None:
        key = record["cell"], record["episode"]
        seen = self.waiting.setdefault(key, {})
        tree, ok = record["tree"], record["result"] == "SUCCESS"
        if tree in seen:  # the same episode twice (an edited results file): counted once
            return
        for other, other_ok in seen.items():
            a, b = sorted((tree, other))
            self.counts[a, b][(ok, other_ok) if a == tree else (other_ok, ok)] += 1
        seen[tree] = ok
        if len(seen) == self.trees:
            del self.waiting[key]

    def paired(self, a: int, b: int) -> dict:
        count = self.counts[a, b]
        return {"a": a, "b": b, "episodes": sum(count.values()), "both": count[True, True],
                "only_a": count[True, False], "only_b": count[False, True], "neither": count[False, False]}


class Report:
    """A sweep's report, built from its records as they come (in any order), without
    keeping them: memory grows with trees, grid cells and picture points, not episodes."""

    def __init__(self, trees: list[str], cells: list[dict], variation: dict):
        self.trees, self.cells = trees, cells
        self.summary = [Group() for _ in trees]
        self.per_cell = [[Group() for _ in trees] for _ in cells]
        self.pairs = Pairs(len(trees))
        self.binned = _binned_range(variation)
        self.bins = [[Group() for _ in range(BINS)] for _ in trees] if self.binned else None
        self.finished = 0

    def add(self, record: dict) -> None:
        t, c = record["tree"], record["cell"]
        position = (c, record["episode"])
        self.finished += 1
        self.summary[t].add(record, position)
        if 0 <= c < len(self.cells):
            self.per_cell[c][t].add(record, position)
        if self.bins is not None:
            path, low, high = self.binned
            self.bins[t][bin_of(record["vary"][path], low, high)].add(record, position)
        self.pairs.add(record)

    def build(self, planned: int, meta: dict) -> dict:
        """The report (a JSON-able dict, the same for the same results in any order)."""
        trees = self.trees
        summary = [{"tree": t, **group.stats()} for t, group in zip(trees, self.summary)]
        report = {"btuf_sweep_report": 1, **meta, "trees": trees, "planned_episodes": planned,
                  "finished_episodes": self.finished, "complete": self.finished == planned, "summary": summary}
        if len(self.cells) > 1:
            report["cells"] = [{"values": cell, "trees": [{"tree": t, **g.stats()} for t, g in zip(trees, groups)]}
                               for cell, groups in zip(self.cells, self.per_cell)]
        if len(trees) > 1:
            report["paired"] = [{**self.pairs.paired(a, b), "a": trees[a], "b": trees[b]}
                                for a in range(len(trees)) for b in range(a + 1, len(trees))]
        return report

    def points(self, report: dict, tree: int) -> tuple[str | None, list[tuple[float, dict]]]:
        """(parameter, [(x, stats of the point)]) of ``tree`` for the picture: along the first
        grid axis, else the first range (in BINS bins), else one point."""
        grid = report["variation"]["grid"]
        if grid:
            path = next(iter(grid))
            points = []
            for x in grid[path]:
                group = _merged(g[tree] for cell, g in zip(self.cells, self.per_cell) if cell[path] == x)
                points.append((x, group.stats()))
            return path, points
        if self.bins is None:
            return None, [(0, self.summary[tree].stats())]
        path, low, high = self.binned
        width = (high - low) / BINS or 1.0
        return path, [(low + (b + 0.5) * width, group.stats()) for b, group in enumerate(self.bins[tree]) if group.n]


BINS = 8  # points of the picture along a range


def _binned_range(variation: dict) -> tuple[str, float, float] | None:
    """(path, low, high) of the first --vary range, which the picture bins (without a grid)."""
    if variation["grid"]:
        return None
    ranges = [(p, v[0], v[1]) for p, v in variation["vary"].items() if isinstance(v, list)]
    return ranges[0] if ranges else None


def bin_of(value: float, low: float, high: float) -> int:
    width = (high - low) / BINS or 1.0
    return min(int((value - low) / width), BINS - 1)


def _merged(groups) -> Group:
    """The counts of several groups as one (a picture's point over several grid cells)."""
    out = Group()
    for group in groups:
        out.n += group.n
        out.ok += group.ok
        out.ticks += group.ticks
        out.sim_time.total += group.sim_time.total
    return out


def build(records, trees: list[str], cells: list[dict], planned: int, meta: dict) -> dict:
    """The report of ``records`` (an iterable, read once)."""
    report = Report(trees, cells, meta.get("variation") or {"grid": {}, "vary": {}})
    for record in records:
        report.add(record)
    return report.build(planned, meta)


def lines(report: dict) -> list[str]:
    """The report as people read it (stderr)."""
    out = []
    for s in report["summary"]:
        if not s["episodes"]:
            continue
        lo, hi = s["ci95"]
        line = (f"{s['tree']}: {s['successes']} of {s['episodes']} succeeded ({s['success_rate']:.0%}, "
                f"95% CI {lo:.0%}–{hi:.0%}; mean {s['mean_ticks']:.0f} ticks, {s['mean_sim_time']:.1f} s simulated)")
        out.append(line)
        if s["common_failure"]:
            f = s["common_failure"]
            out.append(f"  most common failure ({f['count']}×): {f['node']}: {f['reason']}")
    for p in report.get("paired", []):
        out.append(f"paired over {p['episodes']} episodes: both succeeded {p['both']}, only {p['a']} {p['only_a']}, "
                   f"only {p['b']} {p['only_b']}, neither {p['neither']}")
    return out
