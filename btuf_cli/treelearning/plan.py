"""From explained demonstrations to the tree's plan: the goal, the actions in demonstrated
order, the prerequisites the demonstrations began with already, and the chained branches
that only some demonstrations needed.

- *Goal*: the facts that hold at the end of every demonstration and did not at its start
  (or those given). The guided goal is a fallback — one holding condition ends the run — so
  its conditions are the goal facts the last goal-achieving action makes hold; a goal fact
  achieved earlier would stop the actions after it. Actions after that one are left out.
- *Prerequisites*: the world as it starts (measured where the demonstration recorded it,
  else the scene's declared facts) is pushed through the actions' declared effects; an
  action whose requirement does not hold there gets, before it, a skill that achieves it
  (backward chaining, as FreeArm before a reach shown from home).
- *Several demonstrations*: their action lists are aligned (longest common subsequence
  of the skills); an action only some of them show becomes fallback[fact?, sequence[action]]
  before the first later action that requires the fact it achieved.
Pure Python.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from btuf_cli.analysis.factflow import literal
from btuf_cli.errors import BtufError

MAX_CHAIN = 8  # prerequisites chained for one requirement, at most


@dataclass
class Step:
    """One action of the plan."""

    skill: object          # explain.Candidate
    params: dict = field(default_factory=dict)
    made_true: frozenset = frozenset()   # what it achieved in the demonstration (or was chained for)
    segment: object = None  # explain.Segment; None: a prerequisite
    why: str = ""


@dataclass
class Item:
    """A step of the merged plan: the same skill in several demonstrations."""

    skill: object
    steps: dict = field(default_factory=dict)  # demonstration index → Step
    chain_for: str | None = None  # the fact of its chained branch; None: a plain action


def goal_facts(shown: list, given: list[str]) -> list[str]:
    """The goal: the ``given`` conditions (each made to hold in every demonstration), or the
    facts that every demonstration made hold by its end."""
    if given:
        for fact in given:
            missing = [demo.where for demo, _samples, segments in shown
                       if not any(fact in seg.made_true for seg in segments)]
            if len(missing) == len(shown):
                raise BtufError(f"--goal {fact}: no demonstration makes it hold")
            if missing:
                raise BtufError(f"--goal {fact}: {missing[0]} does not make it hold (a goal is achieved in every "
                                f"demonstration)")
        return list(dict.fromkeys(given))
    common = None
    for _demo, samples, _segments in shown:
        made = samples[-1].facts - samples[0].facts
        common = made if common is None else common & made
    if not common:
        raise BtufError("no fact holds at the end of every demonstration that did not at its start: nothing to "
                        "learn as the goal (name one with --goal)")
    return sorted(common)


def step_of(segment) -> Step:
    """The action an explained segment shows."""
    return Step(segment.chosen, dict(segment.params), segment.made_true, segment, segment.why)


def steps_of(segments, goal: list[str]) -> list[Step]:
    """The explained segments' actions up to the last one that made a goal fact hold."""
    last = max((k for k, s in enumerate(segments) if s.made_true & set(goal)), default=None)
    if last is None:
        raise BtufError(f"no segment achieves the goal ({', '.join(goal)})")
    return [step_of(s) for s in segments[:last + 1]]


def _achiever(skills, text: str, state: dict, depth: int):
    """A skill that achieves ``text`` from ``state`` (its own prerequisites first), as steps
    whose effects ``state`` takes on; None if no skill can."""
    for skill in skills:
        if text in skill.achieves:
            trial = dict(state)
            before = prerequisites(skills, skill, trial, depth + 1)
            if before is not None:
                fact, want = literal(text)
                step = Step(skill, made_true=frozenset({fact} if want else ()),
                            why=f"the world starts without {text}, which a later action requires")
                apply(trial, step)
                state.clear()
                state.update(trial)
                return before + [step]
    return None


def prerequisites(skills, skill, state: dict, depth: int = 0) -> list[Step] | None:
    """Steps that bring about the requirements of ``skill`` that ``state`` (fact → bool, as
    far as known) says do not hold; ``state`` moves on through them (None: no skill can)."""
    if depth > MAX_CHAIN:
        return None
    added: list[Step] = []
    for text in skill.requires:
        fact, want = literal(text)
        if state.get(fact, want) == want:
            continue
        chained = _achiever(skills, text, state, depth)
        if chained is None:
            return None
        added += chained
    return added


def apply(state: dict, step: Step) -> None:
    """The declared effects of a step: achieved facts hold, violated ones are unknown."""
    for text in step.skill.achieves:
        fact, want = literal(text)
        state[fact] = want
    for text in step.skill.violates:
        state.pop(literal(text)[0], None)
    if step.segment is not None:  # what the demonstration measured
        for fact in step.segment.made_true:
            state[fact] = True
        for fact in step.segment.made_false:
            state[fact] = False


def with_prerequisites(skills, steps: list[Step], start: dict) -> list[Step]:
    """``steps`` with the prerequisites that the world's start lacks chained in before them."""
    state = dict(start)
    out: list[Step] = []
    for step in steps:
        out += prerequisites(skills, step.skill, state) or []
        apply(state, step)
        out.append(step)
    return out


def _key(step: Step) -> tuple:
    return (step.skill.entry.plugin, step.skill.name)


def _lcs(a: list, b: list) -> list[tuple[int, int]]:
    """Index pairs of a longest common subsequence of two key lists (the leftmost one)."""
    n, m = len(a), len(b)
    table = [[0] * (m + 1) for _ in range(n + 1)]
    for i in range(n - 1, -1, -1):
        for j in range(m - 1, -1, -1):
            table[i][j] = table[i + 1][j + 1] + 1 if a[i] == b[j] else max(table[i + 1][j], table[i][j + 1])
    pairs, i, j = [], 0, 0
    while i < n and j < m:
        if a[i] == b[j]:
            pairs.append((i, j))
            i, j = i + 1, j + 1
        elif table[i + 1][j] >= table[i][j + 1]:
            i += 1
        else:
            j += 1
    return pairs


def merge(plans: list[list[Step]]) -> list[Item]:
    """One plan from several: aligned by skill; every item knows which demonstrations show it."""
    items = [Item(s.skill, {0: s}) for s in plans[0]]
    for d, plan in enumerate(plans[1:], 1):
        pairs = _lcs([_key(next(iter(it.steps.values()))) for it in items], [_key(s) for s in plan])
        merged, i, j = [], 0, 0
        for a, b in pairs + [(len(items), len(plan))]:
            merged += items[i:a]
            merged += [Item(s.skill, {d: s}) for s in plan[j:b]]
            if a < len(items):
                items[a].steps[d] = plan[b]
                merged.append(items[a])
            i, j = a + 1, b + 1
        items = merged
    every = set(range(len(plans)))
    for k, item in enumerate(items):
        if set(item.steps) != every:
            item.chain_for = _chain_fact(item, items[k + 1:])
    return items


def _chain_fact(item: Item, later: list[Item]) -> str:
    """The fact an action only some demonstrations show is chained for: the one it achieved
    that a later action requires (else the first it achieved)."""
    achieved = sorted(set().union(*(s.made_true for s in item.steps.values())))
    for other in later:
        for text in other.skill.requires:
            fact, want = literal(text)
            if want and fact in achieved:
                return fact
    if not achieved:
        raise BtufError(f"{item.skill.name} appears in only some demonstrations and achieves no fact there: it "
                        f"cannot become a chained branch")
    return achieved[0]


def chain_position(items: list[Item], k: int) -> int:
    """Where the chained item ``k`` goes: before the first later plain action that requires its fact."""
    fact = items[k].chain_for
    for j in range(k + 1, len(items)):
        if items[j].chain_for is None and fact in {literal(t)[0] for t in items[j].skill.requires if literal(t)[1]}:
            return j
    return k


def params_of(item: Item, defaults: dict) -> dict:
    """One value per fitted parameter: the lower median over the demonstrations (defaults where
    a demonstration did not show it), left out where that is the default."""
    keys = sorted(set().union(*(s.params for s in item.steps.values())))
    out = {}
    for key in keys:
        values = sorted(s.params.get(key, defaults.get(key)) for s in item.steps.values())
        value = values[(len(values) - 1) // 2]
        if value != defaults.get(key):
            out[key] = value
    return out


def goal_conditions(items: list[Item], goal: list[str]) -> list[str]:
    """The goal facts the last goal-achieving action makes hold (the guided goal's conditions)."""
    for item in reversed(items):
        made = set().union(*(s.made_true for s in item.steps.values()))
        found = [f for f in goal if f in made]
        if found:
            return found
    raise BtufError(f"no action achieves the goal ({', '.join(goal)})")
