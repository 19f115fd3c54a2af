"""Facts as skills declare them: conditional effects (``skips_when_achieved``), facts with
parameters as one notion, and advice that names the real cause - in `btuf check`,
`btuf plugins --check` and a run's suggestions."""

from __future__ import annotations

import types
from dataclasses import replace

import pytest

import fact_world
import null_promises
from btuf_cli import api
from btuf_cli.analysis import check
from btuf_cli.api import Condition, Param, Skill, hookimpl
from btuf_cli.document import adapt, edits, store
from btuf_cli.document.model import Node
from btuf_cli.plugins.registry import load_registry
from btuf_cli.running import facts
from btuf_pybullet import plugin as pybullet_plugin
from test_check_soundness import run_in_null_world


def plugin(name, skills=(), conditions=()):
    module = types.ModuleType(name)

    @hookimpl
    def btuf_register_skills(register):
        for skill in skills:
            register(skill)

    @hookimpl
    def btuf_register_conditions(register):
        for condition in conditions:
            register(condition)

    module.btuf_register_skills, module.btuf_register_conditions = btuf_register_skills, btuf_register_conditions
    return module


def guided(*actions, goals=(), chains=()):
    tree = edits.new_guided("t")
    for goal in goals:
        name, params = goal if isinstance(goal, tuple) else (goal, {})
        tree, _ = edits.add_leaf(tree, "condition", name, params)
    for action in actions:
        tree, _ = edits.add_leaf(tree, "action", action)
    for at, condition, skill in chains:
        tree, _ = edits.chain(tree, condition, [(skill, {})], at=at)
    return tree


@pytest.fixture(scope="module")
def facts_registry():
    return load_registry(no_plugins=True, extra=[("facts", fact_world)])


@pytest.fixture(scope="module")
def pybullet():
    return load_registry(no_plugins=True, extra=[("pybullet", pybullet_plugin)])


def lines(report):
    return [f.line() for f in report.findings]


# --- conditional effects ---------------------------------------------------------------


def test_skips_when_achieved_is_optional_and_off_by_default():
    assert api.API_VERSION == "1.1"
    skill = Skill("Old", "A plugin written for API 1.0.", "x:y")
    assert skill.skips_when_achieved is False
    registry = load_registry(no_plugins=True, extra=[("old", plugin("old", [skill]))])
    (entry,) = registry.entries["skills"]["Old"]
    assert entry.skips_when_achieved is None and "skips_when_achieved" not in entry.as_json()


def test_a_skill_that_skips_itself_undoes_nothing_where_its_goal_holds(facts_registry):
    """GrabKey declares that it lets the door fall shut, but only when it has to take the key:
    with the key in hand it does nothing, and SwitchLightOn still finds the door open."""
    holding = guided("FetchKey", "UnlockDoor", "FetchKey", "GrabKey", "SwitchLightOn", goals=["LightOn"])
    report = check.check(holding, facts_registry, "null")
    assert not report.findings, lines(report)
    assert run_in_null_world(holding, facts_registry)[0].result == "SUCCESS"
    # Without the key it acts, and the door shuts: that violation stays an error.
    taking = guided("FetchKey", "UnlockDoor", "GrabKey", "SwitchLightOn", goals=["LightOn"])
    (error,) = [f for f in check.check(taking, facts_registry, "null").findings if f.severity == "error"]
    assert error.rule == "violated-subgoal" and error.node == "a3" and error.related == ("a4",)
    assert run_in_null_world(taking, facts_registry)[0].result == "FAILURE"


def test_pybullet_declares_which_skills_skip_themselves():
    skipping = {s.name for s in pybullet_plugin.SKILLS if s.skips_when_achieved}
    assert skipping == {"FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper",
                        "LiftObjectFromTableWithArm", "RemoveObstacleWithGripper"}


def test_a_second_obstacle_removal_after_the_reach_is_no_violation(pybullet):
    """Phase 3 with another RemoveObstacleWithGripper after the reach: it runs only where the
    obstacle is gone already (the chained branch saw to it), so it does nothing there."""
    tree = guided("FreeArmFromUnderneathTable", "ReachObjectWithArm", "RemoveObstacleWithGripper",
                  "GraspObjectWithGripper", "LiftObjectFromTableWithArm", "InspectObjectWhileLiftedFromTable",
                  "PlaceObjectOnTable", goals=["ObjectPlacedOnTable"],
                  chains=[(1, "ObstacleRemoved", "RemoveObstacleWithGripper")])
    for scene in (None, "pick_place", "pick_place_obstacle"):
        report = check.check(tree, pybullet, "pybullet", scene)
        assert not [f for f in report.findings if f.severity != "note"], lines(report)


# --- facts with parameters ----------------------------------------------------------------

EDGE = plugin(
    "edge",
    skills=[Skill("Idler", "Rest.", "x:y", simulators=("null",)),
            Skill("PushToEdge", "Push the box near the edge.", "x:y", simulators=("null",),
                  achieves=("ObjectNearTableEdge(margin=0.20)",)),
            Skill("PushFar", "Push it far.", "x:y", simulators=("null",), achieves=("ObjectNearTableEdge(width=1)",))],
    conditions=[Condition("ObjectNearTableEdge", "Near the edge?", "x:y", simulators=("null",),
                          params=(Param("margin", float, 0.1, "how near (m)"),))],
)


@pytest.fixture(scope="module")
def edge():
    return load_registry(no_plugins=True, extra=[("edge", EDGE)])


def test_a_fact_with_parameters_is_written_one_way(edge):
    assert facts.canonical(edge, "ObjectNearTableEdge(margin=0.20)") == "ObjectNearTableEdge(margin=0.2)"
    assert facts.canonical(edge, "!ObjectNearTableEdge(margin=0.1)") == "!ObjectNearTableEdge"  # the default
    assert facts.condition_of("!ObjectNearTableEdge(margin=0.2)") == "ObjectNearTableEdge"
    assert facts.parse("Near(b=true,a=2)") == ("Near", {"b": True, "a": 2})


def test_plugins_check_knows_facts_with_parameters(edge):
    found = {(f.rule, f.subject if hasattr(f, "subject") else f.node) for f in check.check_plugins(edge)}
    assert ("unknown-fact", "edge:PushToEdge") not in found
    (bad,) = [f for f in check.check_plugins(edge) if f.rule == "unknown-fact"]
    assert bad.node == "edge:PushFar" and "parameter 'width'" in bad.message and "margin" in bad.why


def test_a_goal_with_parameters_is_checked_like_any_other(edge):
    near = guided("PushToEdge", goals=[("ObjectNearTableEdge", {"margin": 0.2})])
    assert "goal-unachieved" not in {f.rule for f in check.check(near, edge, "null").findings}
    nearer = guided("PushToEdge", goals=[("ObjectNearTableEdge", {"margin": 0.05})])
    (finding,) = [f for f in check.check(nearer, edge, "null").findings if f.rule == "goal-unachieved"]
    assert finding.node == "c1" and finding.why == "no action there achieves it"
    empty = guided(goals=[("ObjectNearTableEdge", {"margin": 0.2})])
    (finding,) = [f for f in check.check(empty, edge, "null").findings if f.rule == "empty-actions"]
    assert finding.fixes == ("btuf add-action TREE PushToEdge",)


# --- advice that names the real cause ---------------------------------------------------------


def test_goal_unachieved_names_the_action_that_undoes_it_and_only_then(pybullet):
    alone = guided("FreeArmFromUnderneathTable", goals=["ObstacleRemoved"])
    (finding,) = [f for f in check.check(alone, pybullet, "pybullet").findings if f.rule == "goal-unachieved"]
    assert finding.why == "no action there achieves it"
    assert finding.fixes[0] == "btuf add-action TREE RemoveObstacleWithGripper"
    undone = guided("FreeArmFromUnderneathTable", "ReachObjectWithArm", "Idler", goals=["ObjectReachedWithArm"])
    undone, _ = adapt.configure(undone, "F0", {}, (), {"memory": True})  # no re-check pre-empts the Idler
    (finding,) = [f for f in check.check(undone, pybullet, "pybullet", "pick_place").findings
                  if f.rule == "goal-unachieved"]
    assert finding.why == "a3 Idler undoes it"


def test_the_check_moves_a_later_achiever_rather_than_adding_a_copy(facts_registry):
    tree = guided("UnlockDoor", "FetchKey", goals=["DoorOpen"])
    (finding,) = [f for f in check.check(tree, facts_registry, "null").findings if f.rule == "precondition"]
    assert finding.node == "a1" and finding.fixes[0] == "btuf move TREE a2 --at 0"


def _undone_goal(registry):
    """Done? is the goal; Do achieves it in F0, and Forget, run after F0, undoes it as declared."""
    from btuf_cli.plugins.builtin_behaviours import NullWorld
    from btuf_cli.running import compile as compiler
    from btuf_cli.running.episodes import Spec, episode

    tree = edits.new_guided("t")
    tree, _ = edits.add_leaf(tree, "condition", "Done")
    tree, _ = edits.add_leaf(tree, "action", "null_promises:Do")
    s0 = tree.nodes["S0"]
    tree = tree.with_nodes({"S0": replace(s0, children=("F0", "a9", "I1")), "a9": Node("a9", "action", "Forget")})
    spec = Spec(store.dumps(tree), "t.toml", "null", None)
    return episode(spec, 0, registry, NullWorld(), compiler.plan(tree, registry, "null"), None)


@pytest.mark.parametrize("clash", [False, True])
def test_a_goal_a_later_action_undid_is_explained_not_re_achieved(clash):
    """Not "no action of F0 achieves it" (Do does), and no other plugin's Do to add."""
    other = plugin("clasher", [Skill("Do", "Another Do.", "x:y", simulators=("null",), achieves=("Done",))])
    extra = [("null_promises", null_promises)] + ([("clasher", other)] if clash else [])
    data = _undone_goal(load_registry(no_plugins=True, extra=extra))
    assert data["result"] == "SUCCESS" and data["goal_met"] is False
    assert "a9 Forget ran after F0 succeeded and undoes Done" in data["reason"]
    assert data["suggestions"] == ["btuf move t.toml a9 --at 0"]
    (hint,) = data["hints"]
    assert "a9 Forget ran after F0 succeeded and undoes Done" in hint and "achieves it" not in hint.split(";")[0]


def test_skills_show_which_skills_skip_themselves(capsys):
    from btuf_cli.commands.view import print_skills, skills_json

    registry = load_registry(no_plugins=True, extra=[("facts", fact_world)])
    (grab,) = [s for s in skills_json(registry, "null")["actions"] if s["name"] == "GrabKey"]
    assert grab["skips_when_achieved"] is True
    print_skills(registry, "null")
    out = capsys.readouterr().out
    assert "violates DoorOpen; does nothing where its achieves hold already" in out
