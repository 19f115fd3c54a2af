"""Running totals of many episodes, so that memory does not grow with their number.

``btuf run --episodes N`` and ``btuf sweep`` add each episode as it ends and keep sums
and counts, never the list of every episode: ``--episodes 1000000000`` runs in the
memory of ``--episodes 10``. Episodes may end in any order (worker processes); the
totals do not depend on it (``ExactSum``), so ``--jobs 2`` reports what ``--jobs 1`` does.
"""

from __future__ import annotations

from fractions import Fraction

#: The most episodes a report lists one by one (``btuf run --episodes --json``'s "runs");
#: the totals always cover every episode.
LISTED = 10_000

#: The largest count or seed btuf takes: a signed 64-bit integer, as seeds are handed on.
MOST = 2**63 - 1


def checked_count(value: int, option: str) -> int:
    """Exit 2 for a count that cannot work at all (above 2⁶³−1)."""
    from btuf_cli.errors import BtufError

    if value > MOST:
        raise BtufError(f"{option} must be at most {MOST} (2**63-1)")
    return value


class ExactSum:
    """A sum of floats that is exact until it is read, so the same in any order
    (a plain float sum of the same values in another order may differ in its last bits)."""

    def __init__(self):
        self.total = Fraction(0)

    def add(self, value: float) -> None:
        self.total += Fraction(value)

    def __float__(self) -> float:
        return float(self.total)


class RunTally:
    """The episodes of one ``btuf run --episodes``: totals of every episode, and the first
    ``LISTED`` episodes by index (without their trace) for the report's list."""

    def __init__(self, listed: int = LISTED):
        self.listed = listed
        self.kept: dict[int, dict] = {}
        self.episodes = self.successes = self.goals = self.ticks = 0
        self.sim_time = ExactSum()
        self.goal_false = False  # a success whose goal does not hold
        self.goal_unknown = False  # an episode whose goal did not hold for sure
        self.failed: tuple[int, dict] | None = None  # the first failed episode (by index)
        self.unmet: tuple[int, dict] | None = None  # the first whose goal does not hold

    def add(self, index: int, data: dict) -> None:
        self.episodes += 1
        ok = data["result"] == "SUCCESS"
        self.successes += ok
        self.goals += data.get("goal_met") is True
        self.ticks += data["ticks"]
        self.sim_time.add(data["sim_time"])
        self.goal_false |= data.get("goal_met") is False
        self.goal_unknown |= data.get("goal_met") is not True
        brief = {k: v for k, v in data.items() if k != "trace"}
        if not ok and (self.failed is None or index < self.failed[0]):
            self.failed = index, brief
        if data.get("goal_met") is False and (self.unmet is None or index < self.unmet[0]):
            self.unmet = index, brief
        if index < self.listed:
            self.kept[index] = brief

    def listed_episodes(self) -> list[dict]:
        """The kept episodes in index order."""
        return [self.kept[i] for i in sorted(self.kept)]

    def blamed(self) -> dict | None:
        """The episode the report blames: the first that failed, else the first success
        whose goal does not hold (``episodes.blamed`` over every episode)."""
        chosen = self.failed or self.unmet
        return chosen[1] if chosen else None

    def goal_met(self) -> bool | None:
        """``episodes.goal_met`` over every episode."""
        if self.goal_false:
            return False
        return True if self.episodes and not self.goal_unknown else None
