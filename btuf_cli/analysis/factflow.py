"""The AND-OR fact flow behind `btuf check`: which facts hold where, pushed through a tree.

Each fact has three values - holds (T), does not hold (F), or as the world starts (S:
not known) - and the analysis carries, for every point of the tree, the values each
fact can have on the paths that reach it. A sequence is AND (its children in turn, each
from where the last succeeded), a fallback OR (each from where the last failed). The
README ("Checking a tree") states every rule. Pure data in, pure data out.
"""

from __future__ import annotations

from dataclasses import dataclass

from btuf_cli.document.model import Node, Tree

# --- facts --------------------------------------------------------------------------

HOLDS, FAILS, WORLD = "T", "F", "S"  # a fact holds, does not hold, or as the world starts (unknown)


def literal(text: str) -> tuple[str, bool]:
    """``"!ArmBlockedByTable"`` → ("ArmBlockedByTable", False): a fact and whether it must hold."""
    return (text[1:], False) if text.startswith("!") else (text, True)


def truth(want: bool) -> str:
    return HOLDS if want else FAILS


class Value(tuple):
    """One fact's possible values on the paths that reach a point: ``vals`` ⊆ {T, F, S};
    ``by``: the nodes that set it last ("" for the start); ``broke``: (violator, value)
    pairs of actions that undid it after it held."""

    __slots__ = ()

    def __new__(cls, vals, by=frozenset(), broke=frozenset()):
        return tuple.__new__(cls, (vals, by, broke))

    vals = property(lambda self: self[0])
    by = property(lambda self: self[1])
    broke = property(lambda self: self[2])

    def join(self, other: "Value") -> "Value":
        if self == other:
            return self
        return Value(self[0] | other[0], self[1] | other[1], self[2] | other[2])

    def refined(self, to: str, by=None) -> "Value":
        """Narrowed to one value (by a check, when ``by`` names it)."""
        return Value(ONE[to], self[1] if by is None else by, frozenset(b for b in self[2] if b[1] == to))


ONE = {t: frozenset((t,)) for t in (HOLDS, FAILS, WORLD)}
START = frozenset(("",))
EMPTY = (None, None)  # a flow that reaches nothing


# --- the analysis ----------------------------------------------------------------------


@dataclass
class Leaf:
    """A leaf as the analysis sees it: its declared facts (actions) or checked fact (conditions)."""

    node: Node
    entry: object = None  # the registry entry, None when unknown
    requires: tuple = ()
    achieves: tuple = ()
    violates: tuple = ()
    skips: bool = False  # succeeds at once, changing nothing, where its achieves hold already
    fact: str = ""  # conditions: the fact it checks (name, with its parameters when it has any)


class _Watch:
    """A reactive ancestor's earlier, action-free children: re-checked before an action's
    second tick; a fallback's check that now holds (or a sequence's that now fails) ends
    the ancestor at once. ``exits`` collects the flows that leave that way."""

    __slots__ = ("node", "fallback", "guards", "exits")

    def __init__(self, node: str, fallback: bool, guards: tuple, exits: list):
        self.node, self.fallback, self.guards, self.exits = node, fallback, guards, exits


class Analysis:
    """Facts pushed through the tree. A flow is (ideal, recovery): states reached when every
    skill does what it declares and the world's start is as assumed, and states reached only
    after some action failed anyway (physics) or an assumption about the start broke.
    A state maps facts to Values; a fact it does not name has its start value."""

    def __init__(self, tree: Tree, leaves: dict, start: dict, default: Value, tracked: frozenset, walked=None):
        self.tree, self.leaves, self.start, self.default, self.tracked = tree, leaves, start, default, tracked
        self.inputs: dict = {}  # node id → the flow that reaches it (joined over every visit)
        self.outputs: dict = {}  # node id → (success flow, failure flow)
        self.action_free: set = set()
        self.touched: dict = {}  # node id → facts its actions change
        for node, _ in reversed(walked if walked is not None else list(tree.walk())):
            if node.kind == "action":
                leaf = leaves.get(node.id)
                facts = frozenset(f for f, _ in (leaf.achieves + leaf.violates)) if leaf else frozenset()
                self.touched[node.id] = facts
            else:
                facts = frozenset().union(*(self.touched[c] for c in node.children)) if node.children else frozenset()
                self.touched[node.id] = facts
                if all(c in self.action_free for c in node.children):
                    self.action_free.add(node.id)

    # --- states and flows --------------------------------------------------

    def value(self, state: dict, fact: str) -> Value:
        found = state.get(fact)
        if found is not None:
            return found
        start = self.start.get(fact)
        if start is not None:
            return start
        return self.default if fact in self.tracked else _WORLD_VALUE

    def join_states(self, a, b):
        if a is None:
            return b
        if b is None or a is b:
            return a
        joined = dict(a)
        for fact in set(a) | set(b):
            va, vb = self.value(a, fact), self.value(b, fact)
            joined[fact] = va.join(vb)
        return joined

    def join(self, x, y):
        if x is EMPTY or x == EMPTY:
            return y
        if y is EMPTY or y == EMPTY:
            return x
        return (self.join_states(x[0], y[0]), self.join_states(x[1], y[1]))

    def refine(self, state, fact: str, to: str, by=None):
        """The state where ``fact`` has the value ``to`` (as the check ``by`` found), or None
        when it cannot have it there."""
        if state is None:
            return None
        value = self.value(state, fact)
        if to not in value.vals and WORLD not in value.vals:
            return None
        if value.vals == ONE[to]:
            return state
        changed = dict(state)
        changed[fact] = value.refined(to, by)
        return changed

    def loosen(self, state, facts):
        """The state where ``facts`` may have changed either way (parallel children, partial work)."""
        if state is None or not facts:
            return state
        changed = dict(state)
        for fact in facts:
            value = self.value(state, fact)
            changed[fact] = Value(value.vals | _BOTH, value.by, value.broke)
        return changed

    # --- nodes -------------------------------------------------------------

    def run(self, node_id: str, flow, watches=(), record=True):
        """(success flow, failure flow) of ``node_id`` entered with ``flow``."""
        if flow == EMPTY:
            return EMPTY, EMPTY
        node = self.tree.nodes[node_id]
        kind = node.kind
        if kind == "action":
            out = self._action(node, flow, watches)
        elif kind == "condition":
            out = self._condition(node, flow)
        elif kind == "sequence":
            out = self._sequence(node, flow, watches, record)
        elif kind == "fallback":
            out = self._fallback(node, flow, watches, record)
        elif kind == "parallel":
            out = self._parallel(node, flow, watches, record)
        else:
            out = self._decorator(node, flow, watches, record)
        if node.role == "reset":  # compiled inside SuccessIsFailure: the reset reads as failure
            out = (EMPTY, self.join(*out))
        if record:
            seen = self.inputs.get(node_id)
            self.inputs[node_id] = flow if seen is None else self.join(seen, flow)
            before = self.outputs.get(node_id)
            self.outputs[node_id] = out if before is None else (self.join(before[0], out[0]),
                                                                self.join(before[1], out[1]))
        return out

    def _condition(self, node: Node, flow):
        fact, by = self.leaves[node.id].fact, frozenset((node.id,))
        return ((self.refine(flow[0], fact, HOLDS, by), self.refine(flow[1], fact, HOLDS, by)),
                (self.refine(flow[0], fact, FAILS, by), self.refine(flow[1], fact, FAILS, by)))

    def _action(self, node: Node, flow, watches):
        leaf = self.leaves.get(node.id)
        if leaf is None or leaf.entry is None:
            return flow, flow  # unknown skill: anything may happen (and the run refuses it)
        ok_ideal, bad_ideal, assumed = self._requirements(flow[0], leaf, True)
        ok_recovery, bad_recovery, _ = self._requirements(flow[1], leaf, False)
        # Where it skips itself it succeeds on its first tick: no re-check, no effect.
        skip = (self.skipped(ok_ideal, leaf), self.skipped(ok_recovery, leaf))
        ok = self._recheck((self.acting(ok_ideal, leaf), self.acting(ok_recovery, leaf)), watches)
        success = tuple(self.join_states(skip[part], self._effects(ok[part], leaf, node.id)) for part in (0, 1))
        # It may still fail for reasons no declaration names (physics), part-way through its effects.
        faults = [self.join_states(s, self._effects(s, leaf, node.id)) for s in ok if s is not None]
        recovery_failure = bad_recovery
        for state in [assumed, *faults]:
            recovery_failure = self.join_states(recovery_failure, state)
        return success, (bad_ideal, recovery_failure)

    def _requirements(self, state, leaf: Leaf, ideal: bool):
        """(where all requirements hold, where one is known not to, where one the world decides
        may not). In the ideal flow what the world decides is assumed to hold."""
        if state is None:
            return None, None, None
        ok, bad, assumed = state, None, None
        for fact, want in leaf.requires:
            vals = self.value(state, fact).vals
            if truth(not want) in vals:
                bad = state
            if WORLD in vals:
                if ideal:
                    assumed = state
                else:
                    bad = state
            ok = self.refine(ok, fact, truth(want))
        return ok, bad, assumed

    def acting(self, state, leaf: Leaf):
        """The part of ``state`` where the action does its work: all of it, unless it skips
        itself where its achieves hold already (then where one of them does not)."""
        if state is None or not leaf.skips or not leaf.achieves:
            return state
        if len(leaf.achieves) == 1:
            fact, want = leaf.achieves[0]
            return self.refine(state, fact, truth(not want))
        done = all(self.value(state, f).vals == ONE[truth(w)] for f, w in leaf.achieves)
        return None if done else state  # some of them may not hold yet (not exact, sound)

    def skipped(self, state, leaf: Leaf):
        """The part of ``state`` where a skipping action succeeds at once (None: nowhere)."""
        if state is None or not leaf.skips or not leaf.achieves:
            return None
        for fact, want in leaf.achieves:
            state = self.refine(state, fact, truth(want))
        return state

    def _apply(self, state, leaf: Leaf, node_id: str):
        """The state after the action succeeded: its achieves hold, then its violates do not;
        a skipping action changes nothing where its achieves held already."""
        return self.join_states(self.skipped(state, leaf), self._effects(self.acting(state, leaf), leaf, node_id))

    def _effects(self, state, leaf: Leaf, node_id: str):
        if state is None:
            return None
        changed = dict(state)
        mark = frozenset((node_id,))
        for fact, want in leaf.achieves:
            changed[fact] = Value(ONE[truth(want)], mark)
        for fact, want in leaf.violates:
            before = self.value(changed, fact)
            after = truth(not want)
            held = truth(want) in before.vals or WORLD in before.vals
            changed[fact] = Value(ONE[after], mark, frozenset(((node_id, after),)) if held else frozenset())
        return changed

    def _recheck(self, flow, watches):
        """Before an action's second tick, every reactive ancestor re-checks its earlier checks
        (outermost first) on the state the action started in; what leaves is an exit."""
        for watch in watches:
            for guard in watch.guards:
                if flow == EMPTY:
                    return flow
                holds, fails = self.run(guard, flow, (), record=False)
                if watch.fallback:
                    watch.exits[0] = self.join(watch.exits[0], holds)
                    flow = fails
                else:
                    watch.exits[0] = self.join(watch.exits[0], fails)
                    flow = holds
        return flow

    def _guards(self, node: Node, index: int, watches, exits):
        if node.keeps_memory or index == 0:
            return watches
        guards = tuple(c for c in node.children[:index] if c in self.action_free)
        if not guards:
            return watches
        return watches + (_Watch(node.id, node.kind == "fallback", guards, exits),)

    def _sequence(self, node: Node, flow, watches, record):
        if not node.children:
            return (EMPTY, flow) if node.role == "actions" else (flow, EMPTY)  # an empty action list fails
        exits = [EMPTY]
        failure, current = EMPTY, flow
        for index, child in enumerate(node.children):
            if current == EMPTY:
                break
            success, fails = self.run(child, current, self._guards(node, index, watches, exits), record)
            failure = self.join(failure, fails)
            current = success
        return current, self.join(failure, exits[0])

    def _fallback(self, node: Node, flow, watches, record):
        exits = [EMPTY]
        success, current = EMPTY, flow
        for index, child in enumerate(node.children):
            if current == EMPTY:
                break
            holds, fails = self.run(child, current, self._guards(node, index, watches, exits), record)
            success = self.join(success, holds)
            current = fails
        return self.join(success, exits[0]), current

    def _parallel(self, node: Node, flow, watches, record):
        children = node.children
        if not children:
            return flow, EMPTY
        every = frozenset().union(*(self.touched[c] for c in children))
        outs = []
        for child in children:
            others = frozenset().union(*(self.touched[c] for c in children if c != child))
            outs.append(self.run(child, (self.loosen(flow[0], others), self.loosen(flow[1], others)), watches, record))
        policy = node.policy if node.policy is not None else "all"
        need = len(children) if policy == "all" else 1 if policy == "one" else int(policy)
        failure = EMPTY
        for success, fails in outs:
            failure = self.join(failure, fails)
        failure = (self.loosen(failure[0], every), self.loosen(failure[1], every))
        if need > len(children):
            return EMPTY, failure
        if need < len(children):
            success = EMPTY
            for out in outs:
                success = self.join(success, out[0])
            return (self.loosen(success[0], every), self.loosen(success[1], every)), failure
        return tuple(self._all_succeeded(flow[part], [out[0][part] for out in outs], children)
                     for part in (0, 1)), failure

    def _all_succeeded(self, state, states, children):
        """After every child of a parallel succeeded: each fact as the children that change it left it."""
        if state is None or any(s is None for s in states):
            return None
        result = dict(state)
        for fact in frozenset().union(*(self.touched[c] for c in children)):
            value = None
            for child, after in zip(children, states):
                if fact in self.touched[child]:
                    here = self.value(after, fact)
                    value = here if value is None else value.join(here)
            result[fact] = value
        return result

    def _decorator(self, node: Node, flow, watches, record):
        if not node.children:
            return flow, flow  # refused by `btuf run`; reported as decorator-empty
        child, name = node.children[0], node.name
        if name in ("repeat", "retry"):
            return self._loop(node, child, flow, watches, record, int(node.params.get("count", 1)))
        success, failure = self.run(child, flow, watches, record)
        if name == "inverter":
            return failure, success
        if name == "success-is-failure":
            return EMPTY, self.join(success, failure)
        if name == "failure-is-success":
            return self.join(success, failure), EMPTY
        if name == "success-is-running":
            return EMPTY, failure
        if name == "failure-is-running":
            return success, EMPTY
        midway = (self.loosen(flow[0], self.touched[child]), self.loosen(flow[1], self.touched[child]))
        if name == "running-is-success":
            return self.join(success, midway), failure
        if name == "running-is-failure":
            return success, self.join(failure, midway)
        if name == "timeout":  # durations are no declaration: a time-out is a failure like physics
            return success, self.join(failure, (None, self.join_states(midway[0], midway[1])))
        return success, failure  # one-shot: its child's result, once a run

    def _loop(self, node: Node, child: str, flow, watches, record, count: int):
        """repeat: the child must succeed ``count`` times in a row; retry: up to ``count`` tries.
        Beyond 16 rounds the rounds' flows are joined until nothing changes (sound, not exact)."""
        repeat = node.name == "repeat"
        settled, current = EMPTY, flow
        exact = count <= 16
        for _ in range(max(count, 1) if exact else 64):
            success, failure = self.run(child, current, watches, record)
            settled = self.join(settled, failure if repeat else success)
            following = success if repeat else failure
            if exact:
                current = following
                if current == EMPTY:
                    break
            else:  # every round from the join of all rounds' starts, until that settles
                widened = self.join(current, following)
                if widened == current:
                    break
                current = widened
        return (current, settled) if repeat else (settled, current)


_BOTH = frozenset((HOLDS, FAILS))
_WORLD_VALUE = Value(ONE[WORLD], START)


# --- what a run starts with ----------------------------------------------------------


def declared_leaf(registry, node, entry) -> Leaf:
    """An action as the analysis sees it: its skill's facts, each written the one way."""
    from btuf_cli.running.facts import canonical

    if entry is None:
        return Leaf(node, entry)

    def declared(texts):
        return tuple(literal(canonical(registry, f)) for f in texts)

    return Leaf(node, entry, declared(entry.requires), declared(entry.achieves), declared(entry.violates),
                bool(entry.skips_when_achieved))


def declared_facts(registry, checked=()) -> frozenset:
    """Every fact a skill declares: the facts the check reasons about; and of the facts
    ``checked`` by conditions, those whose condition some skill declares a fact of (with
    other parameters, say): ``Near(margin=0.3)?`` is tracked when a skill achieves ``Near``."""
    from btuf_cli.running.facts import canonical, condition_of

    declared = frozenset(literal(canonical(registry, f))[0] for entries in registry.entries["skills"].values()
                         for e in entries for f in (*e.requires, *e.achieves, *e.violates))
    conditions = {condition_of(f) for f in declared}
    return declared | {f for f in checked if condition_of(f) in conditions}


def start_facts(registry, simulator: str, scene: str | None) -> tuple[dict, bool]:
    """(fact → HOLDS/FAILS known when a run starts, closed world?) for a simulator and a scene.

    ``scene`` None means any of the simulator's registered scenes: a scene's fact counts
    only when every one of them agrees. A scene that is no registered name (a file) adds nothing."""
    from btuf_cli.running.facts import canonical

    known: dict = {}
    closed = False
    for entry in registry.entries["simulators"].get(simulator, [])[:1]:
        closed = bool(entry.closed_world)
        for text in entry.facts:
            fact, want = literal(canonical(registry, text))
            known[fact] = truth(want)
    scenes = [e for entries in registry.entries["scenes"].values() for e in entries if e.simulator == simulator]
    if scene is not None:
        scenes = [e for e in scenes if e.name == scene][:1]
    if not scenes:
        return known, closed
    per_scene = [dict((literal(t)[0], truth(literal(t)[1])) for t in (canonical(registry, f) for f in e.facts))
                 for e in scenes]
    for fact in set().union(*per_scene):
        values = {facts.get(fact) for facts in per_scene}
        if len(values) == 1 and None not in values:
            known[fact] = values.pop()
        else:
            known[fact] = WORLD  # the scenes disagree: the world decides
    return known, closed
