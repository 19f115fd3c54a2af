"""The tree document: plain, immutable data with no py_trees objects in it.

A tree is a flat table of nodes keyed by id; control nodes list their children's
ids in tick order. Edits (``edits.py``) return new trees that share unchanged
nodes, so they are cheap, pure and trivial to test and undo.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from typing import Any, Iterator, Mapping

from btuf_cli.errors import BtufError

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
#: A node imported from BehaviorTree.CPP that btuf cannot run (``import --allow-unknown``):
#: its label is the BT.CPP tag and its params the attributes, so an export gives it back.
PLACEHOLDER = "placeholder"
ROLES = STRUCTURAL_ROLES + BRANCH_ROLES + (PLACEHOLDER,)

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

# \Z, not $: "$" also matches before a trailing newline, which would let "Reach\n" in.
NAME_RE = re.compile(r"^(?:([A-Za-z_][A-Za-z0-9_.-]*):)?([A-Za-z_][A-Za-z0-9_]*)\??\Z")
ID_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*\Z")
#: C0 and C1 control characters and DEL: never part of a name, label or value, so that a
#: shared tree file cannot retitle a reader's terminal or break a picture.
CONTROL_RE = re.compile(r"[\x00-\x1f\x7f-\x9f]")
#: TOML integers are signed 64-bit; btuf keeps ids and values inside that range.
INT64_MAX = 2**63 - 1
#: The structural nodes every guided tree has: id → (kind, role).
GUIDED_SCAFFOLD = {
    "R0": ("fallback", "root"),
    "S0": ("sequence", "behaviour"),
    "F0": ("fallback", "goal"),
    "S1": ("sequence", "actions"),
    "I1": ("action", "idle"),
    "I0": ("action", "reset"),
}
#: An entry of a tree's ``check.ignore`` list: a rule of ``btuf check``, or a rule at one node.
IGNORE_RE = re.compile(r"^[a-z][a-z0-9-]*(?:@[A-Za-z][A-Za-z0-9_-]*)?\Z")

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
    ignore: tuple[str, ...] = ()  # findings of `btuf check` not to report: "RULE" or "RULE@NODE"
    #: Whether `btuf run` exits 1 when the tree succeeds but its goal does not hold
    #: (None: not set, the file has no such key).
    require_goal: bool | None = None
    #: Not stored in the file: the highest number of each id prefix the tree's history has
    #: handed out (``history.spent``), so that ids which undo took away are not reused.
    spent: Mapping[str, int] = field(default_factory=dict, compare=False, repr=False)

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


def check_text(text: str, what: str, fix: str | None = None) -> str:
    """A name, label or string value: refused when it holds a control character (or is not
    UTF-8), which reading the tree back would refuse. ``fix``: what to do instead."""
    found = CONTROL_RE.search(text)
    if found:
        raise BtufError(f"{what} contains the control character {found.group()!r}; {fix or 'use printable text'}")
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise BtufError(f"{what} is not valid UTF-8 text (a file name's bytes?); {fix or 'give it with --name'}") from None
    return text


def check_fields(node: Node, where: str) -> None:
    """A node's texts and parameter values, as a tree file can hold them and btuf reads them back."""
    for key in ("name", "label", "source", "plugin"):
        value = getattr(node, key)
        if value is not None:
            check_text(value, f"{where}: node {node.id}'s {key}")
    for key, value in node.params.items():
        check_value(value, f"{where}: node {node.id}'s parameter {key}")


def check_changes(before: Tree, after: Tree) -> None:
    """What an edit is about to store, checked as reading the file back checks it (only the
    nodes the edit made or changed), so that no edit writes a tree that btuf then refuses."""
    check_text(after.name, "the tree's name")
    for node_id, node in after.nodes.items():
        if before.nodes.get(node_id) is not node:
            check_fields(node, "the edit")


def check_value(value, what: str):
    """A parameter value as a TOML file can hold it and every run can use it."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        if not -INT64_MAX - 1 <= value <= INT64_MAX:
            raise BtufError(f"{what} = {value} is outside the 64-bit integers a tree file can hold")
    elif isinstance(value, float):
        if value != value or value in (float("inf"), float("-inf")):
            raise BtufError(f"{what} = {value} is not a finite number")
    elif isinstance(value, str):
        check_text(value, what)
    return value


def check_decorator_options(kind: str, params: Mapping[str, Any], what: str) -> None:
    """repeat/retry count: an integer >= 1; timeout duration: finite simulated seconds > 0."""
    allowed = DECORATORS[kind]
    for key in params:
        if key not in allowed:
            options = f"options {', '.join(allowed)}" if allowed else "no options"
            raise BtufError(f"{what}: decorator {kind} takes {options}, not {key!r}")
    for key in allowed:
        if key not in params:
            raise BtufError(f"{what}: decorator {kind} needs --{key}")
        value = params[key]
        if key == "count" and not (isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= INT64_MAX):
            raise BtufError(f"{what}: {kind} --count must be a whole number of at least 1, not {value!r}")
        if key == "duration" and not (
            isinstance(value, (int, float)) and not isinstance(value, bool) and 0 < value < float("inf")
        ):
            raise BtufError(f"{what}: timeout --duration must be a positive, finite number of seconds, not {value!r}")


def validate(tree: Tree, where: str = "tree") -> Tree:
    """Check the document's invariants; raise BtufError naming the first problem."""

    def bad(message: str):
        raise BtufError(f"{where}: {message}")

    if tree.structure not in ("guided", "free"):
        bad(f"structure must be 'guided' or 'free', not {tree.structure!r}")
    if tree.root not in tree.nodes:
        bad(f"root {tree.root!r} is not a node")
    check_text(tree.name, f"{where}: the tree's name")
    for prefix, number in tree.counters.items():
        if isinstance(number, bool) or not isinstance(number, int) or not 0 <= number < INT64_MAX:
            bad(f"counters.{prefix} must be a whole number from 0 to {INT64_MAX - 1}")
    if tree.guided:
        for node_id, (kind, role) in GUIDED_SCAFFOLD.items():
            node = tree.nodes.get(node_id)
            if node is None or node.kind != kind or node.role != role:
                bad(f"a guided tree needs {node_id}, the {role} {kind} (create the tree with `btuf new`)")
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
        if not ID_RE.match(node_id):
            bad(f"node id {node_id!r} is not valid (a letter, then letters, digits, _ or -)")
        if node.kind not in KINDS:
            bad(f"node {node_id}: unknown kind {node.kind!r} (one of {', '.join(KINDS)})")
        if node.is_leaf and node.children:
            bad(f"node {node_id}: a {node.kind} has no children")
        if node.kind == "decorator":
            if node.name not in DECORATORS:
                bad(f"node {node_id}: unknown decorator {node.name!r} (one of {', '.join(DECORATORS)})")
            if len(node.children) > 1:
                bad(f"node {node_id}: a decorator has one child")
            check_decorator_options(node.name, node.params, f"{where}: node {node_id}")
        if node.is_leaf and not NAME_RE.match(node.name):
            bad(f"node {node_id}: {node.name!r} is not a valid name")
        check_fields(node, where)
        if node.role is not None and node.role not in ROLES:
            bad(f"node {node_id}: unknown role {node.role!r}")
        if node.kind == "parallel" and not (
            node.policy in ("all", "one")
            or (isinstance(node.policy, int) and not isinstance(node.policy, bool) and 1 <= node.policy <= INT64_MAX)
        ):
            bad(f"node {node_id}: parallel policy must be 'all', 'one' or a threshold >= 1")
        stack.extend(node.children)
    orphans = sorted(set(tree.nodes) - seen)
    if orphans:
        bad(f"node {orphans[0]!r} is not reachable from the root")
    return tree
