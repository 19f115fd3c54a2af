"""Pure editing operations (the thesis's BTUF functions, 3.3): each takes a tree and
returns ``(new_tree, created_ids)``. Nothing here reads files or prints."""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Mapping, Sequence

from btuf_cli.errors import BtufError
from btuf_cli.document.model import (
    DECORATORS, INT64_MAX, PREFIX, STRUCTURAL_ROLES, Node, Tree, check_decorator_options, check_text, check_value,
    split_name,
)

Leaf = tuple[str, Mapping[str, Any]]  # (name as typed, params)


# --- creating trees -------------------------------------------------------


def new_guided(name: str) -> Tree:
    """The guided base structure of Algorithm 4 / Figure 3.10."""
    nodes = [
        Node("R0", "fallback", "root", ("S0", "I0"), role="root"),
        Node("S0", "sequence", "behaviour", ("F0", "I1"), role="behaviour"),
        Node("F0", "fallback", "goal", ("S1",), role="goal"),
        Node("S1", "sequence", "actions", (), role="actions"),
        Node("I1", "action", "Idler", role="idle", label="idle"),
        Node("I0", "action", "Idler", role="reset", label="reset"),
    ]
    return Tree(name, "guided", "R0", {n.id: n for n in nodes}, {})


def new_free(name: str, root_kind: str = "sequence", memory: bool | None = None, policy=None) -> Tree:
    """An empty root of the user's choice (the thesis's Proposition 2: BTCF-like freedom)."""
    root = _control_node("R0", root_kind, None, memory, policy, None)
    return Tree(name, "free", "R0", {"R0": root}, {})


# --- ids and lookup -------------------------------------------------------


class _Ids:
    """Hands out fresh ids: a prefix and a counter that only grows, so ids are never reused."""

    def __init__(self, tree: Tree):
        self.counters = dict(tree.counters)
        self.spent = tree.spent  # what the history handed out before undos took it back
        self.taken = set(tree.nodes)

    def new(self, key: str) -> str:
        prefix = PREFIX[key]
        number = max(self.counters.get(prefix, 0), self.spent.get(prefix, 0))
        while True:
            number += 1
            if number >= INT64_MAX:
                raise BtufError(f"no more ids with prefix {prefix!r}: its counter is at the 64-bit limit")
            node_id = f"{prefix}{number}"
            if node_id not in self.taken:
                break
        self.counters[prefix] = number
        self.taken.add(node_id)
        return node_id


def resolve(tree: Tree, target: str) -> Node:
    """A TARGET is an id, or a skill/condition name that appears once in the tree."""
    target = target.strip()
    if target in tree.nodes:
        return tree.nodes[target]
    bare = target[:-1] if target.endswith("?") else target
    matches = [n for n in tree.nodes.values() if n.is_leaf and n.name == bare]
    if len(matches) == 1:
        return matches[0]
    if len(matches) > 1:
        ids = ", ".join(sorted(n.id for n in matches))
        raise BtufError(f"{target!r} appears {len(matches)} times ({ids}); give an id")
    raise BtufError(f"no node {target!r} in this tree{_did_you_mean(tree, bare)} (see `btuf show` for ids)")


def _did_you_mean(tree: Tree, typed: str) -> str:
    """The leaves whose names are close to a TARGET that matched none, as ids to give."""
    from btuf_cli.document.names import closest

    leaves: dict[str, list[str]] = {}
    for node in tree.nodes.values():
        if node.is_leaf:
            leaves.setdefault(node.name, []).append(node.id)
    names = closest(typed, sorted(leaves))
    if not names:
        return ""
    return "; did you mean " + ", ".join(f"{', '.join(sorted(leaves[n]))} ({n})" for n in names) + "?"


def _goal_and_actions(tree: Tree, node: Node) -> tuple[Node, Node] | None:
    """For a goal-like fallback (F0 or a chained branch: [conditions…, sequence]) → (it, its action sequence)."""
    if node.kind == "fallback" and node.role in ("goal", "chained") and node.children:
        last = tree.nodes[node.children[-1]]
        if last.role == "actions":
            return node, last
    return None


def _container(tree: Tree, into: str | None, leaf_kind: str) -> tuple[Node, int, int]:
    """Where a new node of ``leaf_kind`` goes: (parent, first allowed index, last allowed index).

    Conditions go into a goal-like fallback before its action sequence; everything else
    into the action sequence. Without ``into``, a guided tree uses F0 and S1.
    """
    if into is None:
        if not tree.guided:
            raise BtufError("this is a free tree: say where with --in TARGET")
        node = tree.nodes["F0"]
    else:
        node = resolve(tree, into)
    if node.role in ("root", "behaviour", "attached"):
        # Descend to the behaviour's goal fallback (R0/S0 of a guided tree, or an attached copy).
        goal = _find_goal(tree, node)
        if goal is not None:
            node = goal
    pair = _goal_and_actions(tree, node)
    if pair is not None:
        goal, actions = pair
        if leaf_kind == "condition":
            return goal, 0, len(goal.children) - 1
        node = actions
    if node.is_leaf:
        raise BtufError(f"{node.id} is {_describe(node)}; --in needs a control node")
    if node.kind == "decorator" and node.children:
        raise BtufError(f"decorator {node.id} already has its one child")
    if node.role in ("idle", "reset"):
        raise BtufError(f"{node.id} is the Idler; nothing can be added inside it")
    return node, 0, len(node.children)


def _find_goal(tree: Tree, node: Node) -> Node | None:
    for child_id in node.children:
        child = tree.nodes[child_id]
        if child.role == "goal":
            return child
        if child.role == "behaviour":
            return _find_goal(tree, child)
    return None


def _position(at: int | None, low: int, high: int, parent: Node) -> int:
    if at is None:
        return high
    if not 0 <= at <= high - low:
        raise BtufError(f"--at {at} is out of range: {parent.id} takes positions 0 to {high - low}")
    return low + at


def _insert(parent: Node, index: int, child_id: str) -> Node:
    children = list(parent.children)
    children.insert(index, child_id)
    return replace(parent, children=tuple(children))


def _leaf(node_id: str, kind: str, text: str, params: Mapping[str, Any]) -> Node:
    plugin, name = split_name(text, kind)
    for key, value in params.items():
        check_value(value, f"--param {key}")
    return Node(node_id, kind, name, params=dict(params), plugin=plugin)


def _control_node(node_id, kind, label, memory, policy, params) -> Node:
    if label is not None:
        check_text(label, "--label")
    if kind in ("sequence", "fallback"):
        if policy is not None:
            raise BtufError(f"--policy is for parallel nodes, not a {kind}")
        default = kind == "sequence"
        return Node(node_id, kind, label or kind, memory=default if memory is None else memory)
    if kind == "parallel":
        if memory is not None:
            raise BtufError("--memory is for sequences and fallbacks")
        return Node(node_id, kind, label or kind, policy=parse_policy(policy))
    if kind in DECORATORS:
        params = dict(params or {})
        check_decorator_options(kind, params, "add-node")
        return Node(node_id, "decorator", kind, params=params, label=label)
    kinds = ", ".join(("sequence", "fallback", "parallel") + tuple(DECORATORS))
    raise BtufError(f"unknown node kind {kind!r} (one of {kinds})")


def parse_policy(policy) -> str | int:
    """A parallel's success policy: 'all', 'one', or a threshold M (succeed when ≥ M children do)."""
    if policy is None:
        return "all"
    if isinstance(policy, int) and not isinstance(policy, bool):
        value = policy
    elif str(policy) in ("all", "one"):
        return str(policy)
    elif str(policy).isascii() and str(policy).isdigit():  # not "²", which isdigit() accepts
        value = int(policy)
    else:
        raise BtufError(f"--policy must be 'all', 'one' or a number of children, not {policy!r}")
    if not 1 <= value <= INT64_MAX:
        raise BtufError("--policy threshold must be at least 1 (and fit in 64 bits)")
    return value


# --- edits ----------------------------------------------------------------


def add_leaf(tree: Tree, kind: str, text: str, params=None, at=None, into=None):
    """add-action / add-condition: append to the guided list, or insert at ``at`` / ``into``."""
    parent, low, high = _container(tree, into, kind)
    index = _position(at, low, high, parent)
    ids = _Ids(tree)
    leaf = _leaf(ids.new(kind), kind, text, params or {})
    return tree.with_nodes({leaf.id: leaf, parent.id: _insert(parent, index, leaf.id)}, counters=ids.counters), [leaf.id]


def add_node(tree: Tree, kind: str, into: str | None = None, at=None, label=None, memory=None, policy=None, params=None):
    """add-node: a control node anywhere (free structure, or inside a guided tree's lists)."""
    if into is None:
        if tree.guided:
            parent, low, high = _container(tree, None, "action")
        else:
            parent, low, high = _container(tree, tree.root, "action")
    else:
        parent, low, high = _container(tree, into, "action")
    index = _position(at, low, high, parent)
    ids = _Ids(tree)
    key = kind if kind in ("sequence", "fallback", "parallel") else "decorator"
    node = _control_node(ids.new(key), kind, label, memory, policy, params)
    return tree.with_nodes({node.id: node, parent.id: _insert(parent, index, node.id)}, counters=ids.counters), [node.id]


def chain(tree: Tree, condition: str, actions: Sequence[Leaf], replace_target=None, at=None, into=None):
    """Backward chaining (Algorithm 9): fallback[condition?, sequence[actions…]].

    With ``replace_target`` the branch takes the place of an action or branch anywhere,
    including inside another chained branch; otherwise it is inserted into an action list.
    """
    if not actions:
        raise BtufError("chain needs at least one --action")
    if replace_target is not None and (at is not None or into is not None):
        raise BtufError("--replace cannot be combined with --at or --in")
    ids = _Ids(tree)
    branch_id = ids.new("chained")
    cond = _leaf(ids.new("condition"), "condition", condition, {})
    seq_id = ids.new("chained-actions")
    leaves = [_leaf(ids.new("action"), "action", name, params) for name, params in actions]
    branch = Node(branch_id, "fallback", cond.name, (cond.id, seq_id), role="chained")
    seq = Node(seq_id, "sequence", "actions", tuple(n.id for n in leaves), role="actions")
    changed = {n.id: n for n in [branch, cond, seq, *leaves]}
    removed: tuple[str, ...] = ()
    if replace_target is not None:
        old = resolve(tree, replace_target)
        if old.id == tree.root:
            raise BtufError(f"--replace takes an action or a branch; {old.id} is the root")
        if old.kind == "condition" or old.role in STRUCTURAL_ROLES:
            raise BtufError(f"--replace takes an action or a branch; {old.id} is {_describe(old)}")
        parent = tree.nodes[tree.parents()[old.id]]
        children = [branch_id if c == old.id else c for c in parent.children]
        changed[parent.id] = replace(parent, children=tuple(children))
        removed = tuple(tree.subtree_ids(old.id))
    else:
        parent, low, high = _container(tree, into, "action")
        changed[parent.id] = _insert(parent, _position(at, low, high, parent), branch_id)
    created = [branch_id, cond.id, seq_id, *(n.id for n in leaves)]
    return tree.with_nodes(changed, removed, ids.counters), created


def remove(tree: Tree, target: str):
    """Remove a leaf or a whole branch. The guided scaffold stays."""
    node = resolve(tree, target)
    if node.id == tree.root:
        raise BtufError(f"{node.id} is the root; it cannot be removed")
    parent_id = tree.parents()[node.id]
    if tree.guided and node.role in STRUCTURAL_ROLES:
        hint = ""
        if tree.nodes[parent_id].role in ("chained", "attached"):
            hint = f"; remove the branch {parent_id} instead"
        raise BtufError(f"{node.id} is part of the guided structure ({_describe(node)}) and cannot be removed{hint}")
    parent = tree.nodes[parent_id]
    kept = tuple(c for c in parent.children if c != node.id)
    return tree.with_nodes({parent.id: replace(parent, children=kept)}, tuple(tree.subtree_ids(node.id))), []


def attach(tree: Tree, other: Tree, name: str, source: str, into=None, at=None):
    """Algorithm 14: add OTHER's behaviour as an alternative, after the other branches and
    before the reset Idler. The branch is a copy with fresh ids, so the tree stays self-contained."""
    check_text(name, "--name")
    check_text(source, f"the attached file's name {source!r}",
               "rename the file, or attach a link to it with a plain name")
    if into is None:
        if not tree.guided:
            raise BtufError("this is a free tree: say where with --in TARGET")
        # Alternatives sit between the behaviour S0 and the reset Idler I0; --at counts among them.
        parent = tree.nodes[tree.root]
        index = _position(at, 1, len(parent.children) - 1, parent)
    else:
        parent = resolve(tree, into)
        if parent.is_leaf or (parent.kind == "decorator" and parent.children):
            raise BtufError(f"{parent.id} cannot take another child")
        index = _position(at, 0, len(parent.children), parent)
    ids = _Ids(tree)
    copies: dict[str, Node] = {}
    top_ids = _behaviour_of(other)
    parents = other.parents()

    def copy(node_id: str, key: str | None = None) -> str:
        """Copy a subtree with fresh ids, handed out in tick order (no recursion: trees
        may be thousands of levels deep)."""
        fresh: dict[str, str] = {}
        for node, _ in other.walk(node_id):
            own_key = key if node.id == node_id and key else None
            fresh[node.id] = ids.new(own_key or _id_key(node, other.nodes.get(parents.get(node.id, ""))))
        for old_id, new_id in fresh.items():
            node = other.nodes[old_id]
            copies[new_id] = replace(node, id=new_id, children=tuple(fresh[c] for c in node.children))
        return fresh[node_id]

    if len(top_ids) == 1:
        top = copy(top_ids[0], "attached")
        copies[top] = replace(copies[top], role="attached", label=name, source=source)
    else:
        top = ids.new("attached")
        children = tuple(copy(c) for c in top_ids)
        copies[top] = Node(top, "fallback", name, children, role="attached", label=name, source=source)
    copies[parent.id] = _insert(parent, index, top)
    return tree.with_nodes(copies, counters=ids.counters), [top]


def _id_key(node: Node, parent: Node | None) -> str:
    """Which id prefix a copied node gets (see model.PREFIX)."""
    if node.is_leaf or node.role == "chained":
        return node.kind if node.is_leaf else "chained"
    if node.role == "actions" and parent is not None and parent.role == "chained":
        return "chained-actions"
    return node.kind


def _behaviour_of(tree: Tree) -> list[str]:
    """What attaching a tree adds: a guided tree's root children but its reset Idler; a free tree's root."""
    if not tree.guided:
        return [tree.root]
    return [c for c in tree.nodes[tree.root].children if tree.nodes[c].role != "reset"]


def _describe(node: Node) -> str:
    if node.role:
        return f"the {node.role} {node.kind}"
    return f"{'an' if node.kind[0] in 'aeiou' else 'a'} {node.kind}"
