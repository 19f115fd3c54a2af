"""The repair loop: measure, gather candidates, try each, keep the best that also holds
on fresh seeds, apply it, and again, until the target or the edit budget.

Deterministic: every decision is a function of the sets of episode results (a Score is
keyed by seed), ties go to the candidate btuf proposed first, and a candidate stops
early only once it cannot beat the best so far — which cannot change which one wins.
The work is handed in (``Hooks``), so the rule is tested without a simulator.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from btuf_cli.repair.candidates import Candidate
from btuf_cli.repair.evaluate import Score


@dataclass
class Hooks:
    """What the loop needs done: ``score(text, seeds, beat)`` measures a tree,
    ``gather(text, score)`` lists its candidates, ``make(text, candidate)`` the tree the
    candidate makes of it (None where the edit is refused), ``keep(step, text)`` applies a
    kept candidate and returns the tree's text after it (None: not applied), ``tell`` a
    line of progress for people."""

    score: Callable[..., Score]
    gather: Callable[[str, Score], list[Candidate]]
    make: Callable[[str, Candidate], str | None]
    keep: Callable[["Step", str], str | None]
    tell: Callable[[str], None] = lambda line: None


@dataclass
class Step:
    """One kept (or last refused) candidate and what it was measured at."""

    candidate: Candidate
    before: Score  # the tree, on the search's seeds
    after: Score  # the candidate, on the same seeds
    after_text: str = ""  # the tree the candidate makes
    fresh_before: Score | None = None  # the tree on fresh seeds
    fresh_after: Score | None = None  # the candidate on the same fresh seeds
    tried: list = field(default_factory=list)  # (candidate, score) of every candidate tried
    episodes: int = 0
    wall_time: float = 0.0


@dataclass
class Outcome:
    start: Score
    final: Score
    steps: list[Step]
    stop: str  # why the loop ended: target, budget, no-candidate, fresh-seeds, declined
    refused: Step | None = None  # the best candidate that was not kept, when one was found

    @property
    def reached(self) -> bool:
        return self.stop == "target"


def seeds(first: int, episodes: int, block: int) -> list[int]:
    """Block 0: the search's seeds; block k > 0: the k-th validation's, disjoint from all others."""
    start = first + block * episodes
    return list(range(start, start + episodes))


def repair(text: str, hooks: Hooks, first_seed: int, episodes: int, target: float, budget: int,
           counted: Callable[[], int] = lambda: 0) -> Outcome:
    """Repair the tree ``text``: see the module docstring. ``counted()``: episodes run so far."""
    search = seeds(first_seed, episodes, 0)
    current = start = hooks.score(text, search)
    hooks.tell(_measured("the tree", current))
    steps: list[Step] = []
    while True:
        if current.rate >= target:
            return Outcome(start, current, steps, "target")
        if len(steps) >= budget:
            return Outcome(start, current, steps, "budget")
        began, spent = time.perf_counter(), counted()
        step = best_candidate(text, current, search, hooks)
        if step is None:
            return Outcome(start, current, steps, "no-candidate")
        fresh = seeds(first_seed, episodes, len(steps) + 1)
        step.fresh_before = hooks.score(text, fresh)
        step.fresh_after = hooks.score(step.after_text, fresh, step.fresh_before.successes)
        hooks.tell(f"  on fresh seeds {fresh[0]}..{fresh[-1]}: the tree {_rate(step.fresh_before)}, "
                   f"with it {_rate(step.fresh_after)}")
        step.episodes, step.wall_time = counted() - spent, time.perf_counter() - began
        if step.fresh_after.successes <= step.fresh_before.successes:
            return Outcome(start, current, steps, "fresh-seeds", step)
        applied = hooks.keep(step, step.after_text)
        if applied is None:
            return Outcome(start, current, steps, "declined", step)
        text, current = applied, step.after
        steps.append(step)


def best_candidate(text: str, current: Score, search: list[int], hooks: Hooks) -> Step | None:
    """The candidate with the most successes on ``search``, more than the tree's, the
    first proposed among equals; None when none raises the goal rate."""
    best: Step | None = None
    tried: list = []
    made = {text}
    for candidate in hooks.gather(text, current):
        new = hooks.make(text, candidate)
        if new is None or new in made:  # refused, or a tree already tried
            continue
        made.add(new)
        beat = max(current.successes, best.after.successes if best else 0)
        score = hooks.score(new, search, beat)
        tried.append((candidate, score))
        hooks.tell(f"  {candidate.command}: {_rate(score)}")
        if score.successes > beat:
            best = Step(candidate, current, score, new)
        if best is not None and best.after.successes == best.after.planned:
            break  # nothing can beat it
    if best is not None:
        best.tried = tried
    return best


def _rate(score: Score) -> str:
    ran = len(score.results)
    text = f"{score.successes} of {ran}"
    return text + (f" (stopped: cannot beat the best; {score.planned} planned)" if score.stopped else "")


def _measured(what: str, score: Score) -> str:
    return f"{what}: goal held in {score.successes} of {score.planned} episodes"
