"""Asking the operator for help: concrete adaptation commands for a failed run.

The suggestions come from the plugins' metadata (``requires``/``achieves`` of skills;
facts are condition names, a ``!`` prefix negates) and from the world at the moment
the run failed: each fact the failed action requires is checked by building its
condition and ticking it once (:func:`evaluate_facts`). Nothing here changes the tree.
"""

from __future__ import annotations

import shlex

from btuf_cli.running import facts
from btuf_cli.document.model import STRUCTURAL_ROLES, Tree


def evaluate_facts(compiled, registry, simulator: str, sim, failure) -> None:
    """Fill ``failure.facts`` with the facts the failed action requires, as they are now."""
    if failure.kind not in ("action", "error") or failure.node not in compiled.plan.leaves:
        return
    world = facts.World(registry, simulator, sim)
    entry = compiled.plan.leaves[failure.node].entry
    for requirement in entry.requires:
        fact, _ = facts.split(requirement)
        if fact not in failure.facts:
            failure.facts[fact] = world.check(fact)[0]


def _achievers(registry, simulator: str, fact: str, exclude: str | None = None) -> list[str]:
    """The skills that achieve ``fact`` in ``simulator``, each as an edit would name it
    (``plugin:Name`` where the bare name would be ambiguous or mean another plugin's)."""
    return [registry.typed("skills", entry) for entry in achieving(registry, simulator, fact, exclude)]


def achieving(registry, simulator: str, fact: str, exclude: str | None = None) -> list:
    """The registry entries of the skills that achieve ``fact`` in ``simulator``."""
    found = []
    fact = facts.canonical(registry, fact)
    for name, entries in sorted(registry.entries["skills"].items()):
        if name == exclude:
            continue
        for entry in entries:
            if entry.works_with(simulator) and fact in {facts.canonical(registry, f) for f in entry.achieves}:
                found.append(entry)
    return found


def _condition(registry, simulator: str, fact: str) -> str | None:
    """The condition that checks ``fact`` in ``simulator``, as an edit would name it; None if there is
    none, or the fact has parameters (`btuf chain --condition` takes none)."""
    if facts.parse(fact)[1]:
        return None
    try:
        entry = registry.find("conditions", fact, None, simulator)
    except Exception:  # noqa: BLE001 - no condition (or no clear one): nothing to chain on
        return None
    return registry.typed("conditions", entry)


def _where(tree: Tree, node_id: str) -> tuple[str, int] | None:
    """(parent id, index) of a node inside a sequence, or None."""
    parent_id = tree.parents().get(node_id)
    if parent_id is None:
        return None
    parent = tree.nodes[parent_id]
    if parent.kind != "sequence":
        return None
    return parent_id, parent.children.index(node_id)


def _placement(tree: Tree, parent_id: str, index: int | None) -> list[str]:
    """``--in``/``--at`` words that put a new node at ``index`` of ``parent_id``."""
    words = []
    guided_list = tree.guided and parent_id == "S1" and tree.nodes.get("S1") is not None and tree.nodes["S1"].role == "actions"
    if not guided_list:
        words += ["--in", parent_id]
    if index is not None:
        words += ["--at", str(index)]
    return words


def _add_action(tree: Tree, target: str, skill: str, parent_id: str, index: int | None) -> str:
    words = ["btuf", "add-action", target, skill, *_placement(tree, parent_id, index)]
    return " ".join(shlex.quote(w) for w in words)


def _chain_before(tree: Tree, target: str, fact: str, skill, parent_id: str, index: int | None) -> str:
    """``btuf chain`` of ``fact`` with one skill, or a list of skills run in turn."""
    actions = [w for s in ([skill] if isinstance(skill, str) else skill) for w in ("--action", s)]
    words = ["btuf", "chain", target, *_placement(tree, parent_id, index), "--condition", fact, *actions]
    return " ".join(shlex.quote(w) for w in words)


def _move_before(tree: Tree, target: str, skill: str, node_id: str, parent_id: str, index: int) -> tuple[str, str] | None:
    """``(command, id)`` that moves an action ``skill`` which comes later in the same list
    as ``node_id`` (itself, or the chained branch that runs it) to ``index`` of that list,
    just before it: the fix for a misordered action, rather than a second copy. One
    elsewhere in the tree may be needed where it is, so it is not proposed."""
    siblings = tree.nodes[parent_id].children
    for child_id in siblings[siblings.index(node_id) + 1:]:
        child = tree.nodes[child_id]
        runs = [child] if child.kind == "action" else []
        if child.role == "chained":
            runs = [tree.nodes[c] for c in tree.nodes[child.children[-1]].children] if child.children else []
        if any(n.kind == "action" and n.name == skill for n in runs):
            words = ["btuf", "move", target, child_id, "--at", str(index)]
            return " ".join(shlex.quote(w) for w in words), child_id
    return None


def _reset_params(tree: Tree, target: str, node, entry) -> list[tuple[str, str]]:
    """``btuf set … --unset KEY`` for each parameter a failed action ran with that is not
    its skill's default: a wrong parameter is fixed where it is, not by a new node."""
    declared = {p["name"]: p for p in (entry.params if entry else [])}
    out = []
    for key in sorted(node.params):
        if key in declared and node.params[key] != declared[key].get("default"):
            default = declared[key].get("default")
            command = " ".join(shlex.quote(w) for w in ("btuf", "set", target, node.id, "--unset", key))
            out.append((command, f"{node.id} ran with {key}={node.params[key]!r}, not its default {default!r}; "
                                 f"if that is why it failed, set it back (or `btuf set {shlex.quote(target)} {node.id} "
                                 f"{key}=VALUE`)"))
    return out


def _run_again(target: str, run_options, *words: str) -> str:
    """A `btuf run` command for the same tree with the run's own options (simulator,
    scene, seed …), so that it reproduces that run."""
    return " ".join(shlex.quote(w) for w in ("btuf", *words, target, *run_options))


def suggest(tree: Tree, target: str, registry, simulator: str, failure, run_options=(),
            debug: bool = False) -> list[tuple[str, str]]:
    """``[(command, why), …]`` for a failed run (or a success whose goal does not hold);
    empty when there is nothing concrete to say.
    ``run_options`` are the run's own words (``--simulator null --seed 3`` …), kept in
    the `btuf run` commands it suggests; with ``debug`` the run printed its tracebacks
    already, so ``--debug`` is not suggested."""
    if failure is None:
        return []
    quote = shlex.quote
    out: list[tuple[str, str]] = []
    node = tree.nodes.get(failure.node) if failure.node else None

    if failure.kind in ("action", "error") and node is not None and node.kind == "action":
        try:
            entry = registry.find("skills", node.name, node.plugin, simulator)
        except Exception:  # noqa: BLE001 - advice must never break a run
            entry = None
        this = registry.typed("skills", entry) if entry else node.name
        where = _where(tree, node.id)
        posts = [c for c in (_condition(registry, simulator, f) for f in (entry.achieves if entry else [])
                             if not f.startswith("!")) if c]
        for requirement in entry.requires if entry else []:
            fact, negated = facts.split(requirement)
            holds = failure.facts.get(fact)
            if holds is not None and holds != negated:
                continue  # the requirement was met
            state = "unknown" if holds is None else ("held" if holds else "did not hold")
            need = f"{node.shown_name} needs {'not ' if negated else ''}{fact}, which {state} when it failed"
            check = None if negated else _condition(registry, simulator, fact)
            for skill in _achievers(registry, simulator, requirement, exclude=node.name):
                moved = _move_before(tree, target, skill, node.id, *where) if where is not None else None
                if moved is not None:
                    out.append((moved[0], f"{need}; {skill} ({moved[1]}) achieves {requirement} but runs after "
                                          f"{node.shown_name}: move it before"))
                    continue
                if where is not None and check is not None:
                    # The thesis's way (3.2.4): a condition-action pair before the action,
                    # so the skill runs only when the precondition does not hold.
                    out.append((_chain_before(tree, target, check, skill, *where),
                                f"{need}; backward chaining: check {fact}? first and run {skill} only when it does not hold"))
                if where is not None:
                    parent_id, index = where
                    out.append((_add_action(tree, target, skill, parent_id, index),
                                f"{need}; {skill} achieves {requirement}: run it first"))
                if posts:
                    command = (f"btuf chain {quote(target)} --replace {quote(node.id)} --condition {quote(posts[0])} "
                               f"--action {quote(skill)} --action {quote(this)}")
                    out.append((command, f"{need}; backward chaining: when {posts[0]}? does not hold, "
                                         f"run {skill} and then {node.shown_name}"))
        if not out and failure.kind == "error" and not debug:
            out.append(_debug_again(target, run_options, node))
        out += _reset_params(tree, target, node, entry)
    elif failure.kind in ("goal", "condition") and node is not None and node.kind == "condition":
        achievers = _achievers(registry, simulator, node.name)
        goal = tree.nodes.get(failure.goal) if failure.goal else None
        for skill in achievers:
            if goal is not None:
                words = ["btuf", "add-action", target, skill]
                if not (tree.guided and goal.role == "goal" and goal.id == "F0"):
                    words += ["--in", goal.id]
                out.append((" ".join(quote(w) for w in words),
                            f"{node.shown_name} does not hold and no action achieves it; {skill} does"))
            else:
                where = _where(tree, node.id)
                if where is not None:
                    out.append((_add_action(tree, target, skill, *where),
                                f"{node.shown_name} does not hold; {skill} achieves it: run it before the check"))
        if not achievers:
            out.append(("btuf skills", f"no installed skill declares that it achieves {node.name}; pick one by hand"))
    elif failure.kind == "unmet" and node is not None and failure.undone_by in tree.nodes:
        out += _undone(tree, target, registry, simulator, node, failure)
    elif failure.kind == "unmet" and node is not None and failure.goal in tree.nodes:
        # The run succeeded, but its goal does not hold: the actions did not achieve it.
        goal = tree.nodes[failure.goal]
        present = {tree.nodes[i].name for i in tree.subtree_ids(goal.id) if tree.nodes[i].kind == "action"}
        achievers = _achievers(registry, simulator, node.name)
        for skill in (k for k in achievers if k not in present):
            words = ["btuf", "add-action", target, skill]
            if not (tree.guided and goal.role == "goal" and goal.id == "F0"):
                words += ["--in", goal.id]
            out.append((" ".join(quote(w) for w in words),
                        f"{node.shown_name} does not hold after the run, and no action of {goal.id} achieves it; "
                        f"{skill} does (with the actions it requires before it)"))
        if not achievers:
            out.append(("btuf skills", f"no installed skill declares that it achieves {node.name}; pick one by hand"))
    elif failure.kind == "goal":
        out.append((f"btuf add-action {quote(target)} SKILL", "the tree has no actions yet (see `btuf skills`)"))
    elif failure.kind == "limit" and failure.reason.startswith("stopped"):
        flag = "--max-ticks" if "--max-ticks" in failure.reason else "--timeout"
        kept = _without(run_options, flag)
        out.append((_run_again(target, kept, "run") + f" {flag} N",
                    f"the run hit its {flag} limit; give it longer if the running action was making progress"))
    if failure.kind == "error" and node is not None and not out and not debug:  # a condition or control node that raised
        out.append(_debug_again(target, run_options, node))
    return out


def _debug_again(target: str, run_options, node) -> tuple[str, str]:
    return (_run_again(target, run_options, "--debug", "run"),
            f"{node.shown_name} raised an exception or returned no valid status; --debug prints where")


def _undone(tree: Tree, target: str, registry, simulator: str, check, failure) -> list[tuple[str, str]]:
    """A goal that held and that a later action undid, as it declares: adding an achiever
    would not help. Where the undoer comes after the achiever in one list, run it before."""
    undoer = tree.nodes[failure.undone_by]
    cause = (f"{check.shown_name} does not hold after the run: {undoer.id} {undoer.shown_name} ran after "
             f"{failure.goal} succeeded and undoes {check.name}")
    where = _where(tree, undoer.id)
    if where is not None and undoer.role not in STRUCTURAL_ROLES:
        siblings = tree.nodes[where[0]].children
        for index, sibling in enumerate(siblings[:where[1]]):
            runs = [tree.nodes[i] for i in tree.subtree_ids(sibling) if tree.nodes[i].kind == "action"]
            if any(registry.typed("skills", e) in _achievers(registry, simulator, check.name)
                   for n in runs for e in _entries(registry, n, simulator)):
                command = " ".join(shlex.quote(w) for w in ("btuf", "move", target, undoer.id, "--at", str(index)))
                return [(command, f"{cause}; run it before {sibling}, which achieves it")]
    return [(f"btuf show {shlex.quote(target)}", f"{cause}; no added action would keep it: change the goal, "
                                                 f"or what runs after {failure.goal}")]


def _entries(registry, node, simulator: str) -> list:
    try:
        return [registry.find("skills", node.name, node.plugin, simulator)]
    except Exception:  # noqa: BLE001 - advice must never break a run
        return []


def _without(words, flag: str) -> list[str]:
    """Command-line words without ``flag`` and its value."""
    kept, skip = [], False
    for word in words:
        if skip:
            skip = False
        elif word == flag:
            skip = True
        else:
            kept.append(word)
    return kept
