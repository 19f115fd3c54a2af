"""Hostile XML must cost what ordinary XML of its size costs.

Goal: btuf's lenient pre-scan (``btcpp_import.strict``) of 128 KB of unclosed ``<!--``
within 3x its scan of 128 KB of ordinary BT.CPP XML (closed comments, attributes with
``&`` and ``<`` in them). Each unclosed comment once made the scan search the rest of the
file again: quadratic, about a minute for these 128 KB. Median of N rounds, interleaved.
"""

from __future__ import annotations

import os
import statistics
import time

ROUNDS = int(os.environ.get("BTUF_BENCH_ROUNDS", "21"))
SIZE = 128 * 1024


def run() -> list[dict]:
    from btuf_cli.interchange.btcpp_import import strict

    element = '<Action ID="Say" text="a &amp; b &lt; c"/><!-- a note -- kept -->\n'
    ordinary = "<root>" + element * (SIZE // len(element)) + "</root>"
    hostile = "<root>" + "<!--" * (SIZE // 4) + "</root>"
    times: dict[str, list[float]] = {"ordinary": [], "hostile": []}
    for _ in range(ROUNDS):
        for name, text in (("ordinary", ordinary), ("hostile", hostile)):
            started = time.perf_counter()
            strict(text)
            times[name].append(time.perf_counter() - started)
    med = {name: statistics.median(values) for name, values in times.items()}
    return [{"name": "scan of 128 KB of unclosed <!-- vs 128 KB of ordinary XML", "ratio": med["hostile"] / med["ordinary"],
             "goal": 3, "detail": f"{med['hostile'] * 1000:.2f} ms vs {med['ordinary'] * 1000:.2f} ms"}]
