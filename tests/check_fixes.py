"""Applying a `btuf check` fix to a tree in this process: the command lines the check
proposes (add-action, add-condition, chain, move, remove, set), done with the same edit
functions the commands call, so that thousands of fixes can be tried in seconds."""

from __future__ import annotations

import shlex

from btuf_cli.document import adapt, edits
from btuf_cli.document.params import parse as parse_params

_REPEATED = ("--action", "--param", "--unset")
_FLAGS = ("--memory", "--reactive")


#: A fix that names no skill yet (an empty decorator's): a template for the user, not applied.
TEMPLATE = " SKILL"


def apply(tree, command: str):
    """The tree after one fix command (its TREE word is ignored)."""
    words = shlex.split(command)
    assert words[0] == "btuf", command
    verb, _tree, *rest = words[1:]
    args, options = [], {key: [] for key in _REPEATED}
    while rest:
        word = rest.pop(0)
        if word in _FLAGS:
            options[word] = True
        elif word.startswith("--"):
            value = rest.pop(0)
            options.setdefault(word, []).append(value) if word in _REPEATED else options.__setitem__(word, value)
        else:
            args.append(word)
    at = int(options["--at"]) if "--at" in options else None
    into = options.get("--in")
    params = parse_params(options["--param"])
    if verb in ("add-action", "add-condition"):
        kind = "action" if verb == "add-action" else "condition"
        return edits.add_leaf(tree, kind, args[0], params, at, into)[0]
    if verb == "chain":
        actions = [(a, {}) for a in options["--action"]]
        return edits.chain(tree, options["--condition"], actions, options.get("--replace"), at, into)[0]
    if verb == "remove":
        return edits.remove(tree, args[0])[0]
    if verb == "move":
        return adapt.move(tree, args[0], at, into)[0]
    if verb == "set":
        memory = True if "--memory" in options else False if "--reactive" in options else None
        return adapt.configure(tree, args[0], {}, options["--unset"], {"memory": memory})[0]
    raise AssertionError(f"a fix the tests cannot apply: {command}")


def fixed(tree, before, after, finding) -> list[str]:
    """What is wrong with a fix: the finding is still there, or an error is new (as lines).
    An error is new where the tree ran before the fix (or in a node the fix added): a part
    that an earlier failure kept from running may show its own mistakes once reached."""
    def key(f):
        return f.rule, f.node, f.message

    problems = [f"still there: {f.line()}" for f in after.findings if key(f) == key(finding)]
    old = {key(f) for f in before.findings if f.severity == "error"}
    problems += [f"new error: {f.line()}" for f in after.findings if f.severity == "error" and key(f) not in old
                 and (f.node in before.reached or f.node not in tree.nodes)]
    return problems
