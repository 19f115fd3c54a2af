"""Adapting what a tree already has, without starting over: move a node or a branch,
change a node's parameters or settings, swap a leaf's skill. Pure functions like
edits.py's: each takes a tree and returns ``(new_tree, created_ids)``; ids and the
nodes' places in the file stay, so a diff shows exactly what changed."""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable, Mapping, Sequence

from btuf_cli.document.edits import _container, _describe, _goal_and_actions, _insert, _position, parse_policy, resolve
from btuf_cli.errors import BtufError
from btuf_cli.document.model import (
    PLACEHOLDER, STRUCTURAL_ROLES, Node, Tree, check_decorator_options, check_text, check_value, split_name,
)
from btuf_cli.document.params import parse_value

#: The word that names the tree itself as the TARGET of ``set``.
TREE_TARGET = "tree"
#: Settings of control nodes, by kind (decorators: their options too).
CONTROL_SETTINGS = {"sequence": ("label", "memory"), "fallback": ("label", "memory"), "parallel": ("label", "policy")}


# --- move ---------------------------------------------------------------------


def move(tree: Tree, target: str, at: int | None = None, into: str | None = None):
    """Move a node with its whole branch to position ``at`` of its list, or into ``into``
    (where an add with ``--in`` would put it). Ids stay; ``at`` counts as for the add
    commands, in the list without the moved node."""
    node = resolve(tree, target)
    if node.id == tree.root:
        raise BtufError(f"{node.id} is the root; it cannot be moved")
    parents = tree.parents()
    parent_id = parents[node.id]
    if tree.guided and node.role in STRUCTURAL_ROLES:
        hint = f"; move the branch {parent_id} instead" if tree.nodes[parent_id].role in ("chained", "attached") else ""
        raise BtufError(f"{node.id} is part of the guided structure ({_describe(node)}) and cannot be moved{hint}")
    if at is None and into is None:
        raise BtufError("say where to move it: --at N (a position in its list) and/or --in TARGET")
    old = tree.nodes[parent_id]
    without = tree.with_nodes({old.id: replace(old, children=tuple(c for c in old.children if c != node.id))})
    if into is None:
        parent = without.nodes[old.id]
        low, high = _slots(without, parent)
    else:
        destination = resolve(tree, into)
        if destination.id in set(tree.subtree_ids(node.id)):
            where = "itself" if destination.id == node.id else f"{destination.id}, which is inside it"
            raise BtufError(f"cannot move {node.id} into {where}")
        if node.role == "attached" and tree.guided and destination.id == tree.root:
            parent = without.nodes[tree.root]  # back among the alternatives, as attach puts it
            low, high = _slots(without, parent)
        else:
            parent, low, high = _container(without, destination.id, "condition" if node.kind == "condition" else "action")
    index = _position(at, low, high, parent)
    changed = {old.id: without.nodes[old.id]}
    changed[parent.id] = _insert(parent, index, node.id)
    return tree.with_nodes(changed), []


def _slots(tree: Tree, parent: Node) -> tuple[int, int]:
    """The positions a node may take among ``parent``'s children: a guided root's
    alternatives sit between the behaviour and the reset Idler, a goal's conditions
    before its action list."""
    if tree.guided and parent.id == tree.root:
        return 1, len(parent.children) - 1
    if _goal_and_actions(tree, parent) is not None:
        return 0, len(parent.children) - 1
    return 0, len(parent.children)


# --- set ----------------------------------------------------------------------


def configure(tree: Tree, target: str, pairs: Mapping[str, str], unset: Sequence[str] = (),
              flags: Mapping[str, Any] | None = None, check: Callable | None = None):
    """``btuf set``: a leaf's parameters (``pairs`` typed as ``--param`` is, then
    ``check(node, params, unset)`` against what its skill declares), a control node's
    settings (label, memory, policy; a decorator's options), or with the target
    ``tree`` the tree's own settings. ``unset`` returns keys to their defaults."""
    flags = {k: v for k, v in (flags or {}).items() if v is not None}
    both = sorted((set(pairs) | set(flags)) & set(unset))
    if both:
        raise BtufError(f"{both[0]!r} is both set and unset; give one")
    if not (pairs or unset or flags):
        raise BtufError("nothing to set: give KEY=VALUE, --unset KEY, or an option such as --label")
    if target.strip() == TREE_TARGET:
        return _configure_tree(tree, _typed(pairs, flags), unset), []
    node = resolve(tree, target)
    if node.is_leaf:
        if flags:
            raise BtufError(f"--{next(iter(flags))} is for control nodes; {node.id} is {_describe(node)} "
                            f"(give its parameters as KEY=VALUE)")
        return tree.with_nodes({node.id: _configure_leaf(node, pairs, unset, check)}), []
    settings = _typed(pairs, flags)
    allowed = node_settings(node)
    for key in (*settings, *unset):
        if key not in allowed:
            raise BtufError(f"{node.id} is {_describe(node)}: its settings are {', '.join(allowed)}, not {key!r}")
    return tree.with_nodes({node.id: _configure_control(tree, node, settings, unset)}), []


def node_settings(node: Node) -> tuple[str, ...]:
    """What ``set`` may change on a control node (a decorator: its label and options)."""
    if node.kind == "decorator":
        from btuf_cli.document.model import DECORATORS

        return ("label",) + DECORATORS.get(node.name, ())
    return CONTROL_SETTINGS[node.kind]


def _typed(pairs: Mapping[str, str], flags: Mapping[str, Any]) -> dict:
    """Settings given as KEY=VALUE (text) and as options (typed) in one typed dict."""
    twice = sorted(set(pairs) & set(flags))
    if twice:
        raise BtufError(f"{twice[0]!r} is given both as {twice[0]}=… and as --{twice[0]}")
    settings = dict(flags)
    for key, text in pairs.items():
        value = parse_value(text)
        settings[key] = value if key not in ("label", "name") or isinstance(value, str) else text
    return settings


def _configure_leaf(node: Node, pairs: Mapping[str, str], unset: Sequence[str], check) -> Node:
    if node.role == PLACEHOLDER:
        raise BtufError(f"{node.id} is a placeholder for BehaviorTree.CPP's {node.label}; "
                        f"replace it with a skill first (`btuf replace TREE {node.id} SKILL`)")
    params = {k: v for k, v in node.params.items() if k not in unset}
    params.update({key: parse_value(text) for key, text in pairs.items()})
    if check is not None:
        params = check(node, params, tuple(unset))
    for key, value in params.items():
        check_value(value, f"parameter {key}")
    return replace(node, params=dict(params))


def _configure_control(tree: Tree, node: Node, settings: dict, unset: Sequence[str]) -> Node:
    changes: dict = {}
    if "label" in unset:
        changes.update(_labelled(node, _default_label(tree, node)))
    if "label" in settings:
        label = settings["label"]
        if not isinstance(label, str) or not label.strip():
            raise BtufError("--label must be some text")
        changes.update(_labelled(node, check_text(label, "--label")))
    if "memory" in unset:
        changes["memory"] = None
    if "memory" in settings:
        if not isinstance(settings["memory"], bool):
            raise BtufError(f"memory must be true or false, not {settings['memory']!r}")
        changes["memory"] = settings["memory"]
    if "policy" in unset:
        changes["policy"] = "all"
    if "policy" in settings:
        changes["policy"] = parse_policy(settings["policy"])
    if node.kind == "decorator":
        options = {k: v for k, v in node.params.items() if k not in unset}
        options.update({k: v for k, v in settings.items() if k != "label"})
        check_decorator_options(node.name, options, "set")
        changes["params"] = options
    return replace(node, **changes)


def _labelled(node: Node, label: str | None) -> dict:
    """How a label is stored: a decorator's in ``label`` (its name is its kind); other
    control nodes' as their ``name``, and in ``label`` too where they keep one."""
    if node.kind == "decorator":
        return {"label": label}
    if label is None:
        raise BtufError(f"{node.id} is {_describe(node)}; its label cannot be unset (give --label)")
    return {"name": label, **({"label": label} if node.label is not None else {})}


def _default_label(tree: Tree, node: Node) -> str | None:
    """The label a control node had when btuf made it: its kind, its role in the guided
    structure, a chained branch's condition."""
    if node.kind == "decorator":
        return None
    if node.role == "chained" and node.children and tree.nodes[node.children[0]].kind == "condition":
        return tree.nodes[node.children[0]].name
    if node.role in STRUCTURAL_ROLES:
        return node.role
    if node.role is None:
        return node.kind
    return None  # an attached branch keeps the name it was given


def _renamed(tree: Tree, name) -> Tree:
    if not isinstance(name, str) or not name.strip():
        raise BtufError("the tree's name must be some text")
    return replace(tree, name=check_text(name, "name"))


#: Settings of the tree itself (``btuf set TREE tree KEY=VALUE``): key → how a tree takes
#: its typed value.
TREE_SETTINGS: dict[str, Callable[[Tree, Any], Tree]] = {"name": _renamed}


def _configure_tree(tree: Tree, settings: dict, unset: Sequence[str]) -> Tree:
    """The tree's own settings: its ``name``, and the switches stored in the file
    (``settings.SETTINGS``: ``require-goal``), which ``--unset`` turns off. A change to
    the value a switch already has gives back the same tree (no edit is recorded)."""
    from btuf_cli.document import settings as switches

    known = (*TREE_SETTINGS, *switches.SETTINGS)
    for key in (*settings, *unset):
        if key not in known:
            raise BtufError(f"the tree's settings are {', '.join(known)}, not {key!r}")
    if "name" in unset:
        raise BtufError("the tree's name cannot be unset; give name=VALUE")
    changed = tree
    for key, take in TREE_SETTINGS.items():
        if key in settings:
            changed = take(changed, settings[key])
    for key in switches.SETTINGS:
        if key in settings:
            value = settings[key]
            changed, _ = switches.change(changed, key, str(value).lower() if isinstance(value, bool) else str(value))
        elif key in unset:
            changed, _ = switches.change(changed, key, "false")
    return changed


# --- replace ------------------------------------------------------------------


def replace_leaf(tree: Tree, target: str, text: str, params: Mapping[str, Any] | None = None,
                 check: Callable | None = None):
    """Swap the skill of an action (or the condition of a check) in place: the id, the
    position and the label stay; the parameters are the ones given, and those of the old
    leaf that ``check(kind, text, params, old)`` keeps (it validates them against the new
    skill, which may declare the same ones: another plugin's skill of that name). A chained branch named after its
    condition takes the new condition's name; an imported placeholder becomes a real leaf."""
    node = resolve(tree, target)
    if not node.is_leaf:
        raise BtufError(f"replace swaps the skill of an action or a condition; {node.id} is {_describe(node)} "
                        "(use `btuf set` for its settings)")
    if tree.guided and node.role in STRUCTURAL_ROLES:
        raise BtufError(f"{node.id} is part of the guided structure ({_describe(node)}) and cannot be replaced")
    params = dict(params or {})
    if check is not None:
        text, params = check(node.kind, text, params, dict(node.params))
    plugin, name = split_name(text, node.kind)
    for key, value in params.items():
        check_value(value, f"--param {key}")
    placeholder = node.role == PLACEHOLDER
    new = replace(node, name=name, plugin=plugin, params=params, role=None if placeholder else node.role,
                  label=None if placeholder else node.label)
    changed = {node.id: new}
    parent_id = tree.parents().get(node.id)
    parent = tree.nodes.get(parent_id) if parent_id else None
    if (parent is not None and parent.role == "chained" and node.kind == "condition"
            and parent.children[0] == node.id and parent.name == node.name):
        changed[parent.id] = replace(parent, name=name)
    return tree.with_nodes(changed), []
