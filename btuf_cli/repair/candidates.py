"""The edits a repair tries, in the order btuf proposes them: the check's fixes, the
suggestions of the failed episodes (by seed), then what they imply — the action a
suggested skill would stand in front of replaced by that skill, an earlier copy of it
moved there, and every parameter off its skill's default set back.

Suggestions and fixes are command lines; they are split with shlex into argument lists
and never run through a shell. Only edit commands on the tree itself are kept (a
suggested `btuf run --debug …` is no edit). Pure: nothing here reads or writes a file.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass

#: The commands a candidate may be: btuf's edits of one tree.
EDITS = ("add-action", "add-condition", "chain", "remove", "move", "set", "replace")


@dataclass(frozen=True)
class Candidate:
    """One edit: its words after ``btuf`` (the command, then the tree as the user named
    it), and where it came from: ``run``, ``check`` or ``implied``."""

    words: tuple[str, ...]
    source: str

    @property
    def command(self) -> str:
        return shlex.join(("btuf", *self.words))

    def on(self, path: str) -> list[str]:
        """The same edit of another copy of the tree (a scratch copy)."""
        return [self.words[0], path, *self.words[2:]]


def parse(command: str, target: str, source: str) -> Candidate | None:
    """The edit ``command`` makes to the tree ``target``, or None for anything else."""
    try:
        words = shlex.split(command)
    except ValueError:
        return None
    if len(words) < 3 or words[0] != "btuf" or words[1] not in EDITS or words[2] != target:
        return None
    if any(w == "--render" or w.startswith("--render=") for w in words):
        return None  # a picture is a file of the user's, and no part of the edit
    return Candidate(tuple(words[1:]), source)


def gather(failed: list[dict], fixes: list[str], notes: list[str], tree, target: str, registry,
           simulator: str) -> list[Candidate]:
    """Every distinct candidate, in btuf's order: the check's ``fixes`` of its errors and
    warnings (safe by the declarations, whatever the world), the ``suggestions`` of the
    ``failed`` episodes (sorted by seed: what one world showed), the fixes of the check's
    ``notes`` (what the tree takes for granted), then what those imply."""
    proposed = [parse(c, target, "check") for c in fixes]
    proposed += [parse(c, target, "run") for episode in failed for c in episode.get("suggestions", [])]
    proposed += [parse(c, target, "check") for c in notes]
    proposed = [c for c in proposed if c is not None]
    implied = [i for c in proposed for i in _implied(c, tree, target)]
    implied += [parse(c, target, "implied") for c in parameter_resets(tree, target, registry, simulator)]
    return unique(proposed + [c for c in implied if c is not None])


def unique(candidates: list[Candidate]) -> list[Candidate]:
    """The first of each edit (by its words)."""
    seen: dict[tuple, Candidate] = {}
    for candidate in candidates:
        seen.setdefault(candidate.words, candidate)
    return list(seen.values())


def _implied(candidate: Candidate, tree, target: str) -> list[Candidate]:
    """For `add-action TREE K [--in P] --at I`: ``replace`` the action at I of that list by
    K (a wrong skill where K belongs), and ``move`` a copy of K from earlier in that list
    to just before I (it ran, but too early)."""
    words = candidate.words
    if words[0] != "add-action" or len(words) < 3:
        return []
    skill, options = words[2], dict(zip(words[3::2], words[4::2]))
    parent = tree.nodes.get(options.get("--in", "S1"))
    if parent is None or not options.get("--at", "").isdigit():
        return []
    index = int(options["--at"])
    out = []
    if index < len(parent.children):
        node = tree.nodes[parent.children[index]]
        if node.kind == "action" and node.name != _bare(skill):
            out.append(Candidate(("replace", target, node.id, skill), "implied"))
    for position, child in enumerate(parent.children[:index]):
        node = tree.nodes[child]
        if node.kind == "action" and node.name == _bare(skill):
            out.append(Candidate(("move", target, node.id, "--at", str(index - 1)), "implied"))
    return out


def _bare(skill: str) -> str:
    return skill.rpartition(":")[2]


def parameter_resets(tree, target: str, registry, simulator: str) -> list[str]:
    """``btuf set TREE ID --unset KEY`` for every leaf parameter off its skill's default."""
    from btuf_cli.running import suggest

    out = []
    for node, _ in tree.walk():
        if node.kind != "action" or not node.params:
            continue
        try:
            entry = registry.find("skills", node.name, node.plugin, simulator)
        except Exception:  # noqa: BLE001 - a skill that is not installed: the run says so
            continue
        out += [command for command, _ in suggest._reset_params(tree, target, node, entry)]
    return out
