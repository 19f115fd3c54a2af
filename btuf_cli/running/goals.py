"""The final goal check: after a run whose root succeeded, does the goal hold?

In the guided structure the goal fallback F0 = fallback[goal conditions…, actions]
succeeds as soon as its action list succeeds: the actions are trusted to have achieved
the goal (BT.CPP and py_trees trust them the same way). btuf keeps those semantics and
checks afterwards: every goal-like fallback that succeeded in the run — the guided goal
F0, an attached tree's goal, every chained branch — has its conditions ticked once
more, against the world as the run left it.

A goal is met when one of its conditions holds (the goal is a fallback: a second run
would succeed there at its first tick). A chained branch's condition is a sub-goal, a
precondition of what comes after it; when a skill that ran after the branch declares
that it ``violates`` that fact (the Idler opens the gripper that a chained grasp
closed), the sub-goal was undone as declared: it is reported, not counted as unmet.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from btuf_cli.running import facts
from btuf_cli.document.model import Tree

GOAL_ROLES = ("goal", "chained")


@dataclass
class GoalCheck:
    """What the final goal check found."""

    values: dict = field(default_factory=dict)  # condition id → True, False or None (could not be checked)
    met: bool | None = None  # None: no goal condition was checked, or one could not be
    undone: dict = field(default_factory=dict)  # condition id → id of the later action that undid it
    failure: object = None  # engine.Failure of the first goal condition that does not hold
    lines: list = field(default_factory=list)  # (behaviour, old status, new status, message) for the trace

    def as_dict(self) -> dict:
        return {"goal": dict(self.values), "goal_met": self.met, "goal_undone": dict(self.undone)}


def goal_fallbacks(tree: Tree) -> list[tuple[str, list[str]]]:
    """The goal-like fallbacks (role ``goal`` or ``chained``) and their condition ids, in tick order."""
    found = []
    for node, _ in tree.walk():
        if node.kind == "fallback" and node.role in GOAL_ROLES:
            conditions = [c for c in node.children if tree.nodes[c].kind == "condition"]
            if conditions:
                found.append((node.id, conditions))
    return found


def has_goal(tree: Tree) -> bool:
    return bool(goal_fallbacks(tree))


def check(compiled, tracker, ticks: int):
    """Tick the goal conditions of every goal-like fallback that succeeded in the run."""
    from btuf_cli.running.engine import Failure
    from py_trees.common import Status

    tree = compiled.tree
    found = GoalCheck()
    fallbacks = [(f, cs) for f, cs in goal_fallbacks(tree)
                 if tracker.last.get(compiled.behaviour_of[f]) is Status.SUCCESS]
    if not fallbacks:
        return found
    succeeded_at: dict = {}  # behaviour → index of its last change to SUCCESS
    last_at: dict = {}  # behaviour → index of its last change
    for index, change in enumerate(tracker.changes):
        behaviour = change[2]
        last_at[behaviour] = index
        if change[4] is Status.SUCCESS:
            succeeded_at[behaviour] = index
    unknown = False
    for fallback_id, conditions in fallbacks:
        fallback = compiled.behaviour_of[fallback_id]
        results = []
        for condition_id in conditions:
            behaviour = compiled.behaviour_of[condition_id]
            raised = len(compiled.errors)
            holds, message = facts.tick_once(behaviour)
            if len(compiled.errors) > raised:
                holds = None  # it raised: the guard made it FAILURE, but nobody knows
            found.values[condition_id] = holds
            found.lines.append((behaviour, tracker.last.get(behaviour, Status.INVALID), behaviour.status, message))
            results.append((condition_id, holds, message))
        if any(holds for _, holds, _ in results):
            continue
        if tree.nodes[fallback_id].role == "chained":
            undone = _undone_by(compiled, [c for c, _, _ in results], succeeded_at.get(fallback, -1), last_at)
            if undone is not None:
                found.undone.update(undone)
                continue
        known = [(c, m) for c, holds, m in results if holds is False]
        if not known:
            unknown = True
            if found.failure is None:
                c, _, m = results[0]
                node = tree.nodes[c]
                found.failure = Failure(c, f"{node.display_name} could not be checked after the run: {m}", "unchecked",
                                        ticks, goal=fallback_id)
            continue
        if found.failure is None or found.failure.kind == "unchecked":
            c, m = known[0]
            node = tree.nodes[c]
            note = f" ({m})" if m else ""
            winner = _winner(compiled, fallback_id, succeeded_at)
            undone = _undone_by(compiled, [c], succeeded_at.get(fallback, -1), last_at) or {}
            if c in undone:
                action = tree.nodes[undone[c]]
                why = f"{action.id} {action.shown_name} ran after {fallback_id} succeeded and undoes {node.name}"
            elif winner is not None and tree.nodes[winner].kind == "condition":
                why = f"{winner} held when {fallback_id} succeeded, and something after undid it"
            else:
                why = f"{fallback_id} succeeded because its actions did, but they did not achieve it"
            found.failure = Failure(c, f"{node.display_name} does not hold after the run{note}; {why}", "unmet",
                                    ticks, goal=fallback_id, undone_by=undone.get(c))
    if found.failure is not None and found.failure.kind == "unmet":
        found.met = False
    else:
        found.met = None if unknown else True
    return found


def _winner(compiled, fallback_id: str, succeeded_at: dict) -> str | None:
    """The child whose success made the fallback succeed: the last to succeed before it did."""
    end = succeeded_at.get(compiled.behaviour_of[fallback_id], -1)
    best, winner = -1, None
    for child_id in compiled.tree.nodes[fallback_id].children:
        index = succeeded_at.get(compiled.behaviour_of[child_id], -1)
        if best < index <= end:
            best, winner = index, child_id
    return winner


def _undone_by(compiled, conditions, succeeded_at: int, last_at: dict) -> dict | None:
    """{condition id: action id} when every one of ``conditions`` was declared violated by an
    action that ran after the branch succeeded; else None."""
    undone = {}
    for condition_id in conditions:
        node = compiled.tree.nodes[condition_id]
        name = facts.write(node.name, dict(node.params))
        by = None
        for node_id, leaf in compiled.plan.leaves.items():
            if leaf.node.kind == "action" and facts.undoes(leaf.entry, name):
                if last_at.get(compiled.behaviour_of[node_id], -1) > succeeded_at:
                    by = node_id
                    break
        if by is None:
            return None
        undone[condition_id] = by
    return undone


def trace_lines(check: GoalCheck, compiled, tick: int, time: float, extra: dict | None = None):
    """The goal check as trace lines (``"check": "goal"``), after the run's last tick."""
    for behaviour, old, new, message in check.lines:
        line = {"tick": tick, "time": round(time, 6), "node": compiled.node_of[behaviour], "old": old.value,
                "new": new.value, "message": message or "", "check": "goal"}
        if extra:
            line.update(extra)
        yield line
