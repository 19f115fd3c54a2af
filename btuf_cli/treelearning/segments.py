"""Where the facts of a demonstration change: the cut points that learning explains.

A person's hand trembles and a measurement sits on a threshold, so a fact may flicker for a
tick or two; a change counts only when the new value lasts ``MIN_HOLD`` seconds (or to the
end of the demonstration). Pure Python.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from btuf_cli.errors import BtufError

MIN_HOLD = 0.2  # s: a fact that holds (or fails) for less than this between two other values flickered


@dataclass(frozen=True)
class Change:
    """The facts changed at sample ``index`` (the first sample with the new values)."""

    index: int
    made_true: frozenset
    made_false: frozenset


def _runs(values: list[bool]) -> list[list]:
    """[value, first index, end index (exclusive)] for each run of equal values."""
    runs: list[list] = []
    for i, value in enumerate(values):
        if runs and runs[-1][0] == value:
            runs[-1][2] = i + 1
        else:
            runs.append([value, i, i + 1])
    return runs


def _steady(values: list[bool], times: list[float]) -> list[bool]:
    """One condition's values with every inner run shorter than MIN_HOLD given to its neighbours."""
    runs = _runs(values)
    while True:
        short = [k for k in range(1, len(runs) - 1) if times[runs[k][2] - 1] - times[runs[k][1]] < MIN_HOLD - 1e-9]
        if not short:
            break
        k = min(short, key=lambda k: (times[runs[k][2] - 1] - times[runs[k][1]], k))
        before, after = runs[k - 1], runs[k + 1]
        runs[k - 1:k + 2] = [[before[0], before[1], after[2]]]  # its neighbours hold the same value
    out: list[bool] = []
    for value, first, end in runs:
        out += [value] * (end - first)
    return out


def smoothed(demo) -> tuple:
    """The demonstration's samples with their facts freed of flickers (BtufError without a timeline)."""
    if not demo.conditions:
        raise BtufError(f"{demo.where}: the demonstration has no facts timeline")
    times = [s.t for s in demo.samples]
    columns = {name: _steady([name in s.facts for s in demo.samples], times) for name in demo.conditions}
    return tuple(replace(s, facts=frozenset(n for n in demo.conditions if columns[n][i]))
                 for i, s in enumerate(demo.samples))


def changes(samples) -> list[Change]:
    """The cut points: every sample whose facts differ from the one before."""
    found = []
    for i in range(1, len(samples)):
        before, after = samples[i - 1].facts, samples[i].facts
        if before != after:
            found.append(Change(i, after - before, before - after))
    return found
