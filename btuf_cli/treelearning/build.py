"""The learned plan as a tree: a new guided tree (``btuf learn``), or the edit that adds to a
tree what a demonstration shows it lacks (``--adapt``). Both are made of the edit commands'
pure operations (document/edits.py), so a learned tree is one a person could have typed."""

from __future__ import annotations

from btuf_cli.analysis.factflow import literal
from btuf_cli.document import edits
from btuf_cli.errors import BtufError
from btuf_cli.treelearning import plan


def leaf_text(registry, kind: str, entry) -> str:
    """The name an edit takes for a registry entry, ``plugin:Name`` where the leaf records its plugin."""
    typed = registry.typed(kind, entry)
    found, plugin = registry.pin(kind, typed)
    return f"{plugin}:{found.name}" if plugin else found.name


def skill_text(registry, skill) -> str:
    return leaf_text(registry, "skills", skill.entry)


def condition_text(registry, fact: str) -> str:
    entries = registry.entries["conditions"].get(fact)
    if not entries:
        raise BtufError(f"{fact} is no installed condition: the tree cannot check it")
    return leaf_text(registry, "conditions", registry.find("conditions", fact))


def _defaults(item) -> dict:
    return {p["name"]: p["default"] for p in item.skill.entry.params}


def layout(items: list) -> list[tuple[str | None, list]]:
    """The action list in order: (None, [item]) for a plain action, (fact, [items…]) for a
    chained branch (consecutive items chained for one fact before one action share a branch)."""
    before: dict[int, list] = {}
    for k, item in enumerate(items):
        if item.chain_for is not None:
            before.setdefault(plan.chain_position(items, k), []).append(item)
    out: list[tuple[str | None, list]] = []
    for k, item in enumerate(items):
        group: list = []
        for chained in before.get(k, []):
            if group and group[-1].chain_for != chained.chain_for:
                out.append((group[0].chain_for, group))
                group = []
            group.append(chained)
        if group:
            out.append((group[0].chain_for, group))
        if item.chain_for is None:
            out.append((None, [item]))
    return out


def new_tree(name: str, registry, lesson):
    """The guided tree of a lesson."""
    tree = edits.new_guided(name)
    for fact in lesson.conditions:
        tree, _ = edits.add_leaf(tree, "condition", condition_text(registry, fact))
    for fact, items in layout(lesson.items):
        actions = [(skill_text(registry, it.skill), plan.params_of(it, _defaults(it))) for it in items]
        if fact is None:
            tree, _ = edits.add_leaf(tree, "action", actions[0][0], actions[0][1])
        else:
            tree, _ = edits.chain(tree, condition_text(registry, fact), actions)
    return tree


# --- adapting -------------------------------------------------------------------------


def _actions(tree) -> list:
    """The tree's action leaves in tick order, the guided Idlers left out."""
    return [node for node, _ in tree.walk() if node.kind == "action" and node.role not in ("idle", "reset")]


def _requires(registry, node) -> set:
    try:
        entry = registry.find("skills", node.name, node.plugin)
    except BtufError:
        return set()
    return {literal(t)[0] for t in entry.requires if literal(t)[1]}


def lacking(tree, steps: list) -> list:
    """The demonstrated steps whose skill the tree has nowhere."""
    have = {node.name for node in _actions(tree)}
    return [s for s in steps if s.skill.name not in have]


def adapt(tree, registry, steps: list):
    """One edit: a chained branch for each step the tree lacks, before the first action that
    requires what it achieved (else at the end of the action list); ``(tree, created ids)``."""
    created: list[str] = []
    for step in steps:
        achieved = sorted(step.made_true)
        if not achieved:
            raise BtufError(f"{step.skill.name} achieves no fact in the demonstration: btuf cannot tell where it belongs")
        parents = tree.parents()
        into, at, fact = None, None, achieved[0]
        for node in _actions(tree):
            needed = [f for f in achieved if f in _requires(registry, node)]
            if needed:
                fact = needed[0]
                parent = tree.nodes[parents[node.id]]
                into, at = parent.id, parent.children.index(node.id)
                break
        if into is None and not tree.guided:
            into = tree.root
        # fitted parameters are only those off their default (fitting.py)
        tree, ids = edits.chain(tree, condition_text(registry, fact),
                                [(skill_text(registry, step.skill), dict(step.params))], at=at, into=into)
        created += ids
    return tree, created
