"""The tree document: plain, immutable data with no py_trees objects in it.

A tree is a flat table of nodes keyed by id; control nodes list their children's
ids in tick order. Edits (``edits.py``) return new trees that share unchanged
nodes, so they are cheap, pure and trivial to test and undo.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from typing import Any, Iterator, Mapping

from .errors import BtufError

FORMAT_VERSION = 1

CONTROL_KINDS = ("sequence", "fallback", "parallel", "decorator")
LEAF_KINDS = ("action", "condition")
KINDS = CONTROL_KINDS + LEAF_KINDS

#: Decorators btuf offers (each wraps exactly one child), with their options.
DECORATORS = {
    "inverter": (),
    "success-is-failure": (),
    "failure-is-success": (),
    "success-is-running": (),
    "failure-is-running": (),
    "running-is-success": (),
    "running-is-failure": (),
    "one-shot": (),
    "repeat": ("count",),
    "retry": ("count",),
    "timeout": ("duration",),
}

#: Roles of the guided structure (Algorithm 4). Nodes with these roles are the
#: scaffold a user adapts around; they cannot be removed on their own.
STRUCTURAL_ROLES = ("root", "behaviour", "goal", "actions", "idle", "reset")
#: Roles of adapted parts, shown grouped in pictures.
BRANCH_ROLES = ("chained", "attached")
ROLES = STRUCTURAL_ROLES + BRANCH_ROLES

#: Id prefixes for new nodes; ids are never reused within a tree.
PREFIX = {
    "action": "a",
    "condition": "c",
    "chained": "bc",
    "chained-actions": "bs",
    "attached": "p",
    "sequence": "sq",
    "fallback": "fb",
    "parallel": "pl",
    "decorator": "d",
}

#: The plugins that btuf ships: its built-in one (the ``null`` world) and the default
#: simulator's (btuf-pybullet). Their leaves are shown by their bare names.
SHIPPED_PLUGINS = ("builtin", "pybullet")

NAME_RE = re.compile(r"^(?:([A-Za-z_][A-Za-z0-9_.-]*):)?([A-Za-z_][A-Za-z0-9_]*)\??$")
ID_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")


@dataclass(frozen=True)
class Node:
    """One node. ``name`` is the skill/condition for leaves, a label for control nodes
    (the decorator type for decorators)."""

    id: str
    kind: str
    name: str
    children: tuple[str, ...] = ()
    params: Mapping[str, Any] = field(default_factory=dict)
    plugin: str | None = None
    role: str | None = None
    label: str | None = None
    memory: bool | None = None
    policy: str | int | None = None
    source: str | None = None

    @classmethod
    def restore(cls, node_id: str, fields: Mapping[str, Any]) -> "Node":
        """A node from already checked stored fields, filled in without ``__init__``, as
        pickle does: a frozen dataclass's ``__init__`` sets each field through
        ``object.__setattr__``, which makes reading a large tree three times slower."""
        node = object.__new__(cls)
        state = node.__dict__
        state.update(_NODE_DEFAULTS)
        state["id"], state["params"] = node_id, {}
        state.update(fields)
        return node

    @property
    def is_leaf(self) -> bool:
        return self.kind in LEAF_KINDS

    @property
    def keeps_memory(self) -> bool:
        """Whether a sequence/fallback keeps its progress between ticks (README: run semantics).

        Sequences do, so finished actions are not redone; fallbacks re-check their
        conditions every tick, so the tree reacts; the root fallback and attached
        alternatives do, so a running reset Idler or alternative is not pre-empted.
        """
        if self.memory is not None:
            return self.memory
        return self.kind == "sequence" or self.role in ("root", "attached")

    @property
    def display_name(self) -> str:
        """The name as the thesis writes it: conditions carry a trailing ``?``."""
        return f"{self.name}?" if self.kind == "condition" else self.name

    @property
    def shown_name(self) -> str:
        """The name as views and pictures show it: ``plugin:Name`` for a leaf recorded as
        coming from a plugin other than those btuf ships, the bare name otherwise."""
        shown = self.plugin is not None and self.plugin not in SHIPPED_PLUGINS
        return f"{self.plugin}:{self.display_name}" if shown else self.display_name


#: The defaults of Node's fields but id and params (which Node.restore sets itself).
_NODE_DEFAULTS = {"children": (), "plugin": None, "role": None, "label": None, "memory": None, "policy": None,
                  "source": None}


@dataclass(frozen=True)
class Tree:
    name: str
    structure: str  # "guided" or "free"
    root: str
    nodes: Mapping[str, Node]
    counters: Mapping[str, int] = field(default_factory=dict)

    @property
    def guided(self) -> bool:
        return self.structure == "guided"

    def node(self, node_id: str) -> Node:
        try:
            return self.nodes[node_id]
        except KeyError:
            raise BtufError(f"no node with id {node_id!r} in this tree (see `btuf show`)") from None

    def parents(self) -> dict[str, str]:
        """Child id → parent id."""
        return {c: n.id for n in self.nodes.values() for c in n.children}

    def walk(self, start: str | None = None, depth: int = 0) -> Iterator[tuple[Node, int]]:
        """Depth-first, in tick order: (node, depth)."""
        stack = [(start or self.root, depth)]
        while stack:
            node_id, d = stack.pop()
            node = self.nodes[node_id]
            yield node, d
            stack.extend([(c, d + 1) for c in reversed(node.children)])

    def subtree_ids(self, start: str) -> list[str]:
        return [n.id for n, _ in self.walk(start)]

    def depth(self) -> int:
        return max(d for _, d in self.walk()) + 1

    def with_nodes(self, changed: Mapping[str, Node], removed: tuple[str, ...] = (), counters=None) -> "Tree":
        """A new tree with some nodes replaced or added and some removed (shares the rest)."""
        nodes = dict(self.nodes)
        for node_id in removed:
            del nodes[node_id]
        nodes.update(changed)
        return replace(self, nodes=nodes, counters=dict(counters if counters is not None else self.counters))


def split_name(text: str, kind: str) -> tuple[str | None, str]:
    """``plugin:Name`` or ``Name`` (a condition may end in ``?``) → (plugin, Name)."""
    match = NAME_RE.match(text.strip())
    if not match or (text.strip().endswith("?") and kind != "condition"):
        what = "condition" if kind == "condition" else "skill"
        raise BtufError(f"{text!r} is not a valid {what} name (letters, digits and _; optionally plugin:Name)")
    return match.group(1), match.group(2)


def validate(tree: Tree, where: str = "tree") -> Tree:
    """Check the document's invariants; raise BtufError naming the first problem."""

    def bad(message: str):
        raise BtufError(f"{where}: {message}")

    if tree.structure not in ("guided", "free"):
        bad(f"structure must be 'guided' or 'free', not {tree.structure!r}")
    if tree.root not in tree.nodes:
        bad(f"root {tree.root!r} is not a node")
    seen: set[str] = set()
    stack = [tree.root]
    while stack:
        node_id = stack.pop()
        if node_id in seen:
            bad(f"node {node_id!r} appears twice (cycle or shared child)")
        seen.add(node_id)
        node = tree.nodes.get(node_id)
        if node is None:
            bad(f"a child refers to {node_id!r}, which is not a node")
        if node.kind not in KINDS:
            bad(f"node {node_id}: unknown kind {node.kind!r} (one of {', '.join(KINDS)})")
        if node.is_leaf and node.children:
            bad(f"node {node_id}: a {node.kind} has no children")
        if node.kind == "decorator":
            if node.name not in DECORATORS:
                bad(f"node {node_id}: unknown decorator {node.name!r} (one of {', '.join(DECORATORS)})")
            if len(node.children) > 1:
                bad(f"node {node_id}: a decorator has one child")
        if node.is_leaf and not NAME_RE.match(node.name):
            bad(f"node {node_id}: {node.name!r} is not a valid name")
        if node.role is not None and node.role not in ROLES:
            bad(f"node {node_id}: unknown role {node.role!r}")
        if node.kind == "parallel" and not (
            node.policy in ("all", "one") or (isinstance(node.policy, int) and node.policy >= 1)
        ):
            bad(f"node {node_id}: parallel policy must be 'all', 'one' or a threshold >= 1")
        stack.extend(node.children)
    orphans = sorted(set(tree.nodes) - seen)
    if orphans:
        bad(f"node {orphans[0]!r} is not reachable from the root")
    return tree
