"""The fault set of `btuf repair`: seeded mutants of the thesis's phase-2 and phase-3 trees,
each made with btuf's own edit commands from a copy of its tree. The operators: an
action removed, the chained branch removed, two neighbouring actions swapped, an action
moved to the end, a parameter set to a wrong value, a skill replaced by a sibling (another
skill of the task). Every mutant of phase 3 is one edit from a tree that succeeds; every
mutant of phase 2 two (its inverse, and the obstacle branch). Used by tests/test_repair*.py
(a handful) and bench/bench_repair.py (all of them).
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path

from btuf_testing import PICK_INSPECT_PLACE, run_btuf

SKILLS = PICK_INSPECT_PLACE + ["RemoveObstacleWithGripper"]
#: Wrong values a parameter may be given: (key, value) per skill, besides the common ones.
WRONG = {
    "ReachObjectWithArm": [("hover", 0.0)],
    "LiftObjectFromTableWithArm": [("height", 0.0)],
    "PlaceObjectOnTable": [("dx", 0.45)],
    "RemoveObstacleWithGripper": [("aside", 0.0)],
}
COMMON = [("timeout", 0.3), ("speed", 0.05)]
SCENE = ("--scene", "pick_place_obstacle", "--vary", "obstacle.probability=0.5")


@dataclass(frozen=True)
class Mutant:
    name: str  # e.g. phase3-swapped-a3
    base: str  # phase2 or phase3
    operator: str
    edits: tuple[tuple[str, ...], ...]  # btuf command lines (after "btuf"), TREE standing for the file

    def build(self, folder: Path, bases: dict) -> Path:
        path = folder / f"{self.name}.toml"
        _ok("new", path, "--from", bases[self.base], "--name", self.name)
        for words in self.edits:
            _ok(*[str(path) if w == "TREE" else w for w in words])
        return path


def _ok(*argv) -> None:
    code, _, err = run_btuf(*argv)
    assert code == 0, (argv, err)


def build_bases(folder: Path) -> dict:
    """The phase-2 and phase-3 trees, with trees/Makefile's edits."""
    phase2, phase3 = folder / "phase2.toml", folder / "phase3.toml"
    _ok("new", phase2, "--name", "pick-inspect-place")
    _ok("add-condition", phase2, "ObjectPlacedOnTable")
    for skill in PICK_INSPECT_PLACE:
        _ok("add-action", phase2, skill)
    _ok("new", phase3, "--from", phase2, "--name", "pick-inspect-place-obstacle")
    _ok("chain", phase3, "--at", "1", "--condition", "ObstacleRemoved", "--action", "RemoveObstacleWithGripper")
    return {"phase2": phase2, "phase3": phase3}


def mutants(bases: dict, seed: int = 0) -> list[Mutant]:
    """Every mutant of both trees; the wrong values and the siblings drawn from ``seed``."""
    from btuf_cli.document import store

    rng = random.Random(seed)
    out = []
    for base in ("phase2", "phase3"):
        tree = store.load(bases[base])
        listed = tree.nodes["S1"].children
        actions = [n for n in listed if tree.nodes[n].kind == "action"]
        leaves = actions + [n for n in tree.nodes if tree.nodes[n].kind == "action" and n not in listed
                            and tree.nodes[n].name != "Idler"]

        def add(operator, node, *edits):
            out.append(Mutant(f"{base}-{operator}-{node}", base, operator, tuple(edits)))

        for node in actions:
            add("removed", node, ("remove", "TREE", node))
        for node in listed:
            if tree.nodes[node].role == "chained":
                add("branch-removed", node, ("remove", "TREE", node))
        for first, second in zip(listed, listed[1:]):
            if first in actions and second in actions:
                add("swapped", second, ("move", "TREE", second, "--at", str(listed.index(first))))
        for node in actions[:-1]:
            add("moved-to-end", node, ("move", "TREE", node, "--at", str(len(listed) - 1)))
        for node in leaves:
            key, value = rng.choice(WRONG.get(tree.nodes[node].name, []) + COMMON)
            add("wrong-parameter", node, ("set", "TREE", node, f"{key}={value}"))
        for node in leaves:
            sibling = rng.choice([s for s in SKILLS if s != tree.nodes[node].name])
            add("sibling", node, ("replace", "TREE", node, sibling))
    return out
