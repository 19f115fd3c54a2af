"""Where declarations are the truth, `btuf check` is right, and its advice is safe.

500 random guided trees (seeded) are built from the leaves of tests/fact_world.py,
whose skills do exactly what they declare, checked, and run in the null world in this
process. Every tree the check passes without an error must succeed, and no tree that
succeeds gets an error; every action a precondition error names must never succeed in
the run (it fails, or the run never gets there); every part it calls dead must never be
ticked; and every fix of every finding, applied, makes that finding go away without a
new error.
"""

from __future__ import annotations

import random

import pytest

import check_fixes
import fact_world
from btuf_cli.analysis import check
from btuf_cli.document import edits
from btuf_cli.running import engine
from btuf_cli.running import compile as compiler
from btuf_cli.plugins.builtin_behaviours import NullWorld
from btuf_cli.plugins.registry import load_registry

TREES = 500
SKILLS = sorted(fact_world.SKILLS)


@pytest.fixture(scope="module")
def registry():
    return load_registry(no_plugins=True, extra=[("facts", fact_world)])


#: The world's task in order (each step needs what the one before achieves).
PIPELINE = ["FetchKey", "UnlockDoor", "SwitchLightOn", "OpenBox", "FindToy"]


def random_tree(rng: random.Random, name: str = "t"):
    """A guided tree as a user builds one: goal checks, then actions and chained branches
    (nested too) - half of them the task's pipeline with a user's slips (a step left out,
    one too many, a branch), half of them any leaves in any order."""
    tree = edits.new_guided(name)
    for _ in range(rng.choice((0, 1, 1, 2))):
        tree, _ = edits.add_leaf(tree, "condition", rng.choice(fact_world.FACTS))
    if rng.random() < 0.5:
        steps = [s for s in PIPELINE if rng.random() > 0.12]
        if rng.random() < 0.3:
            steps.insert(rng.randint(0, len(steps)), rng.choice(SKILLS))
    else:
        steps = [rng.choice(SKILLS) for _ in range(rng.randint(1, 6))]
    for skill in steps:
        lists = [n.id for n in tree.nodes.values() if n.role == "chained"]
        into = rng.choice(lists) if lists and rng.random() < 0.2 else None
        ticks = {"ticks": rng.randint(1, 3)}
        if rng.random() < 0.35:  # backward chaining: check what the step achieves (or any fact) first
            achieved = [f for f in fact_world.SKILLS[skill][1] if not f.startswith("!")]
            fact = achieved[0] if achieved and rng.random() < 0.7 else rng.choice(fact_world.FACTS)
            tree, _ = edits.chain(tree, fact, [(skill, ticks)], into=into)
        else:
            tree, _ = edits.add_leaf(tree, "action", skill, ticks, into=into)
        if into is not None and rng.random() < 0.2:  # a second check in a branch
            tree, _ = edits.add_leaf(tree, "condition", rng.choice(fact_world.FACTS), into=into, at=0)
    return tree


def run_in_null_world(tree, registry):
    """(result, {node id: set of statuses it ended with}) of one run in the null world."""
    plan = compiler.plan(tree, registry, "null")
    world = NullWorld()
    world.reset(None, 0)
    compiled = compiler.build(plan, world)
    tracker = engine.Tracker()
    result = engine.run(compiled, world, max_ticks=2000, tracker=tracker)
    ended: dict = {}
    for _, _, behaviour, _, new, _ in tracker.changes:
        node = compiled.node_of.get(behaviour)
        if node is not None:
            ended.setdefault(node, set()).add(new.value)
    return result, ended


def test_the_check_is_sound_where_declarations_are_the_truth(registry):
    rng = random.Random(1616)
    passed = flagged = confirmed = fixes = 0
    for number in range(TREES):
        tree = random_tree(rng)
        if rng.random() < 0.15:  # an alternative behaviour
            tree, _ = edits.attach(tree, random_tree(rng, "other"), "other", "other.toml")
        report = check.check(tree, registry, "null")
        errors = [f for f in report.findings if f.severity == "error"]
        result, ended = run_in_null_world(tree, registry)
        where = f"tree {number}: {[f.line() for f in report.findings]}\n{tree.nodes}"
        for finding in report.findings:  # what it calls dead is never ticked
            if finding.rule == "never-runs":
                dead = [finding.node]
            elif finding.rule == "always-holds" and tree.nodes[finding.node].role == "chained":
                dead = [tree.nodes[finding.node].children[-1]]
            else:
                continue
            assert not any(n in ended for n in tree.subtree_ids(dead[0])), (finding.line(), where)
        if result.result == "SUCCESS":
            assert not errors, where
        for finding in report.findings:
            for fix in (f for f in finding.fixes if check_fixes.TEMPLATE not in f):
                after = check.check(check_fixes.apply(tree, fix), registry, "null")
                assert not check_fixes.fixed(tree, report, after, finding), (finding.line(), fix, where)
                fixes += 1
        if not errors:
            passed += 1
            assert result.result == "SUCCESS", where
            continue
        flagged += 1
        for finding in errors:
            if finding.rule == "precondition":
                failing = [finding.node]
            elif finding.rule == "violated-subgoal":
                failing = list(finding.related)
            elif finding.rule == "branch-cannot-succeed":
                failing = [tree.nodes[finding.node].children[-1]]
            else:
                continue
            for node in failing:
                assert "SUCCESS" not in ended.get(node, set()), (node, where)
                confirmed += "FAILURE" in ended.get(node, set())
    # The trees are varied enough for both claims to be tested.
    assert passed >= 100 and flagged >= 100 and confirmed >= 100 and fixes >= 500, (passed, flagged, confirmed, fixes)
