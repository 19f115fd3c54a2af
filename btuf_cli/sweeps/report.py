"""A sweep's report from its results: success rate per tree with a 95% Wilson interval,
per grid cell, the most common failure, mean ticks and simulated time, and the paired
comparison of every two trees over the same episodes. Pure functions on the records."""

from __future__ import annotations

import math
from collections import Counter

Z95 = 1.959963984540054  # the normal quantile of a two-sided 95% interval


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a success rate: honest near 0% and 100%, unlike p ± z·se."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def stats(records: list[dict]) -> dict:
    """What a group of episodes of one tree says."""
    n = len(records)
    ok = sum(r["result"] == "SUCCESS" for r in records)
    low, high = wilson(ok, n)
    failures = [r for r in records if r["result"] != "SUCCESS"]
    common = None
    if failures:  # the node that fails most often, with its most frequent reason
        node, count = Counter(r.get("failed_node") for r in failures).most_common(1)[0]
        reason = Counter(r.get("reason") for r in failures if r.get("failed_node") == node).most_common(1)[0][0]
        common = {"node": node, "reason": reason, "count": count}
    return {
        "episodes": n,
        "successes": ok,
        "success_rate": round(ok / n, 6) if n else None,
        "ci95": [round(low, 6), round(high, 6)],
        "mean_ticks": round(sum(r["ticks"] for r in records) / n, 3) if n else None,
        "mean_sim_time": round(sum(r["sim_time"] for r in records) / n, 6) if n else None,
        "common_failure": common,
    }


def paired(records: list[dict], a: int, b: int) -> dict:
    """Trees ``a`` and ``b`` on the episodes both finished: which succeeded where."""
    by = {}
    for r in records:
        by.setdefault((r["cell"], r["episode"]), {})[r["tree"]] = r["result"] == "SUCCESS"
    pairs = [v for v in by.values() if a in v and b in v]
    count = Counter((v[a], v[b]) for v in pairs)
    return {"a": a, "b": b, "episodes": len(pairs), "both": count[True, True], "only_a": count[True, False],
            "only_b": count[False, True], "neither": count[False, False]}


def build(records: list[dict], trees: list[str], cells: list[dict], planned: int, meta: dict) -> dict:
    """The report (a JSON-able dict, the same for the same results in any order)."""
    records = sorted(records, key=lambda r: (r["tree"], r["cell"], r["episode"]))
    summary = [{"tree": t, **stats([r for r in records if r["tree"] == i])} for i, t in enumerate(trees)]
    report = {"btuf_sweep_report": 1, **meta, "trees": trees, "planned_episodes": planned,
              "finished_episodes": len(records), "complete": len(records) == planned, "summary": summary}
    if len(cells) > 1:
        report["cells"] = [
            {"values": cell, "trees": [{"tree": t, **stats([r for r in records if r["tree"] == i and r["cell"] == c])}
                                      for i, t in enumerate(trees)]}
            for c, cell in enumerate(cells)
        ]
    if len(trees) > 1:
        report["paired"] = [{**paired(records, a, b), "a": trees[a], "b": trees[b]}
                            for a in range(len(trees)) for b in range(a + 1, len(trees))]
    return report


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
