"""The fixes `btuf check` proposes for a missing fact: backward-chained plans of skills, as
the edit commands that add them (or move a later achiever), safe to follow by the
declarations - each plan's requirements are met in turn, it undoes nothing that a later
action needs or a later check finds holding, and, where asked, the rest of the list
then succeeds too. Pure functions of the fact flow; nothing here edits a tree.
"""

from __future__ import annotations

from btuf_cli.analysis.factflow import HOLDS, ONE, declared_leaf, truth
from btuf_cli.running import suggest


class Fixes:
    """What fixes can be proposed in one checked tree (see the module docstring)."""

    def __init__(self, tree, target: str, registry, simulator: str, analysis, leaves: dict, nodes: list, order: dict):
        self.tree, self.target, self.registry, self.simulator = tree, target, registry, simulator
        self.analysis, self.leaves, self.nodes, self.order = analysis, leaves, nodes, order

    def commands(self, state, fact: str, want: bool, parent: str, index: int | None, check_first: bool,
                 exclude: str | None = None, before: str | None = None, rest=None) -> tuple[str, ...]:
        """Commands that make ``fact`` hold at ``index`` of list ``parent`` (None: its end),
        from the flow ``state`` there: a later achiever moved before ``before``, backward
        chaining, or the plan added, best first; with ``rest``, only those after which the
        leaves ``rest`` of the list succeed too."""
        moved, chained, added = [], [], []
        chainable = want and suggest._condition(self.registry, self.simulator, fact)
        later = self.needed_after(before if before is not None else (self.tree.subtree_ids(parent) or [parent])[-1])
        for plan in self.plans(state, fact, want, exclude, later):
            move = suggest._move_before(self.tree, self.target, plan[-1], before, parent, index) if (
                before is not None and len(plan) == 1) else None
            if rest is not None and not self.runs_on(state, plan, [n for n in rest if move is None or n != move[1]]):
                continue
            if move is not None:  # it comes later in the same list: misordered, not missing
                moved.append(move[0])
                continue
            if chainable:
                chained.append(suggest._chain_before(self.tree, self.target, fact, plan, parent, index))
            if len(plan) == 1:
                added.append(suggest._add_action(self.tree, self.target, plan[0], parent, index))
        return tuple(dict.fromkeys(moved + (chained + added if check_first else added + chained)))

    def plans(self, state, fact: str, want: bool, exclude: str | None = None, later=frozenset()) -> list[list[str]]:
        """Skill sequences (as an edit names them), each ending in one that achieves ``fact``,
        whose requirements are met in turn from ``state`` by the declarations and which undo
        none of the facts (fact, want) in ``later`` that hold there: what a fix adds, so that
        the fix brings no new error. Backward chaining, 3 deep."""
        found = []
        for entry in suggest.achieving(self.registry, self.simulator, fact if want else f"!{fact}", exclude):
            plan = self._plan(state, fact, want, entry, 3)
            if plan is not None and not self._undoes(state, plan, later):
                found.append(plan)
        return found

    def _undoes(self, state, plan: list[str], later) -> bool:
        """Whether a step of ``plan``, run from ``state``, undoes a fact of ``later`` that held
        before that step (at the start, or achieved by an earlier step)."""
        for name in plan:
            if state is None:
                return False
            held = {(f, w) for f, w in later if self.analysis.value(state, f).vals == ONE[truth(w)]}
            state = self._after(state, name)
            if any(truth(not w) in self.analysis.value(state, f).vals for f, w in held):
                return True
        return False

    def needed_after(self, node_id: str | None) -> frozenset:
        """The facts (fact, want) that actions after ``node_id`` in tick order require, and
        that conditions there check: what a fix inserted there must leave as it is."""
        start = self.order.get(node_id, -1) if node_id is not None else -1
        needs = set()
        for node in self.nodes[start + 1:]:
            leaf = self.leaves.get(node.id)
            if leaf is not None:
                needs.update(leaf.requires if node.kind == "action" else ((leaf.fact, True),) if leaf.fact else ())
        return frozenset(needs)

    def runs_on(self, state, plan: list[str], rest: list[str]) -> bool:
        """Whether ``plan``, then the leaves ``rest`` of a list, all succeed from ``state`` by the
        declarations (False where a control node there leaves it unknown)."""
        for name in plan:
            state = self._after(state, name)
        for node_id in rest:
            node, leaf = self.tree.nodes[node_id], self.leaves.get(node_id)
            if state is None or leaf is None or (node.kind == "action" and leaf.entry is None):
                return False
            if node.kind == "condition":
                state = self.analysis.refine(state, leaf.fact, HOLDS)
            elif node.kind == "action":
                if any(truth(not w) in self.analysis.value(state, f).vals for f, w in leaf.requires):
                    return False
                state = self.analysis._apply(state, leaf, node_id)
            else:
                return False
        return state is not None

    def _plan(self, state, fact: str, want: bool, entry, depth: int):
        leaf = declared_leaf(self.registry, None, entry)
        steps = []
        for need, wanted in leaf.requires:
            if state is None or truth(not wanted) not in self.analysis.value(state, need).vals:
                continue
            if depth <= 1 or (need, wanted) == (fact, want):
                return None
            found = None
            for other in suggest.achieving(self.registry, self.simulator, need if wanted else f"!{need}", entry.name):
                found = self._plan(state, need, wanted, other, depth - 1)
                if found is not None:
                    break
            if found is None:
                return None
            for name in found:
                state = self._after(state, name)
            steps += found
        if state is not None and any(truth(not w) in self.analysis.value(state, f).vals for f, w in leaf.requires):
            return None  # a later step undid what an earlier one achieved
        return steps + [self.registry.typed("skills", entry)]

    def _after(self, state, typed: str):
        from btuf_cli.document.model import split_name

        plugin, name = split_name(typed, "action")
        entry = self.registry.find("skills", name, plugin, self.simulator)
        return self.analysis._apply(state, declared_leaf(self.registry, None, entry), "")
