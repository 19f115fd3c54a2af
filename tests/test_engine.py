"""Compile + engine semantics on small trees of scripted leaves in the null world."""

from __future__ import annotations

import pytest

from btuf_cli.running import compile as compiler
from btuf_cli.running import engine, suggest
from btuf_cli.plugins.builtin_behaviours import NullWorld
from btuf_cli.errors import BtufError, SimulatorError
from btuf_cli.document.model import Node, Tree, validate
from btuf_cli.plugins.registry import load_registry


@pytest.fixture(scope="module")
def registry():
    return load_registry(no_plugins=True)


def leaf(node_id, name, kind="action", **params):
    return Node(node_id, kind, name, params=params)


def cond(node_id, fact):
    return Node(node_id, "condition", "FactHolds", params={"fact": fact})


def ctl(node_id, kind, *children, memory=None, policy=None, role=None, params=None):
    name = kind if kind in ("sequence", "fallback", "parallel") else kind
    if kind not in ("sequence", "fallback", "parallel"):
        return Node(node_id, "decorator", kind, tuple(children), params=params or {}, role=role)
    return Node(node_id, kind, name, tuple(children), memory=memory, policy=policy, role=role)


def make(root, *nodes, structure="free"):
    return validate(Tree("t", structure, root, {n.id: n for n in nodes}))


def run(tree, registry, world=None, **kw):
    world = world or NullWorld()
    world.reset(None, 0)
    compiled = compiler.build(compiler.plan(tree, registry, "null"), world)
    tracker = engine.Tracker()
    kw.setdefault("max_ticks", 1000)
    result = engine.run(compiled, world, tracker=tracker, **kw)
    lines = list(tracker.lines(compiled))
    return result, lines, compiled


def changes(lines, node):
    return [(line["tick"], line["old"], line["new"]) for line in lines if line["node"] == node]


def guided(*, conditions=(), actions=(), reset=None, extra=(), root_memory=None):
    """The guided structure of Algorithm 4 with the given goal checks and actions."""
    cond_ids = [c.id for c in conditions]
    act_ids = [a.id for a in actions]
    nodes = [
        Node("R0", "fallback", "root", ("S0", *[e.id for e in extra if e.role == "attached"], "I0"), role="root",
             memory=root_memory),
        Node("S0", "sequence", "behaviour", ("F0", "I1"), role="behaviour"),
        Node("F0", "fallback", "goal", (*cond_ids, "S1"), role="goal"),
        Node("S1", "sequence", "actions", tuple(act_ids), role="actions"),
        Node("I1", "action", "Idler", role="idle"),
        reset or Node("I0", "action", "Idler", role="reset"),
        *conditions,
        *actions,
        *extra,
    ]
    return validate(Tree("g", "guided", "R0", {n.id: n for n in nodes}))


# --- sequences and fallbacks -------------------------------------------------------


def test_sequence_with_memory_does_not_redo_finished_actions(registry):
    tree = make("R", ctl("R", "sequence", "a1", "a2", memory=True), leaf("a1", "Wait", ticks=2), leaf("a2", "Wait", ticks=2))
    result, lines, _ = run(tree, registry)
    assert result.result == "SUCCESS" and result.ticks == 5  # a2 starts in the tick a1 finishes
    assert changes(lines, "a1") == [(1, "INVALID", "RUNNING"), (3, "RUNNING", "SUCCESS")]


def test_reactive_sequence_rechecks_its_condition_and_fails_when_it_flips(registry):
    # parallel[ sequence(reactive)[done?, Wait 10], SetFact done=false after 2 ticks ]
    tree = make(
        "P",
        ctl("P", "parallel", "S", "set", policy="all"),
        ctl("S", "sequence", "c", "w", memory=False),
        cond("c", "go"),
        leaf("w", "Wait", ticks=10),
        leaf("set", "SetFact", fact="go", value=False, ticks=2),
    )
    class Preset(NullWorld):  # the fact holds when the run starts
        def reset(self, scene, seed):
            super().reset(scene, seed)
            self.facts["go"] = True

    result, lines, _ = run(tree, registry, Preset())
    assert result.result == "FAILURE"
    assert result.ticks == 4  # the fact flips at tick 3, the check sees it at tick 4
    assert changes(lines, "w")[-1] == (4, "RUNNING", "INVALID")
    assert result.failure.node == "c"


def _goal_met_while_action_runs(registry, memory: bool):
    """fallback[c?, Wait 10 ticks] beside a SetFact that makes c hold after 2 ticks."""
    tree = make(
        "P",
        ctl("P", "parallel", "F", "set", policy="all"),
        ctl("F", "fallback", "c", "w", memory=memory),
        cond("c", "done"),
        leaf("w", "Wait", ticks=10),
        leaf("set", "SetFact", fact="done", ticks=2),
    )
    result, lines, _ = run(tree, registry)
    return result, changes(lines, "w")


def test_reactive_fallback_preempts_running_action_when_goal_holds(registry):
    result, waits = _goal_met_while_action_runs(registry, memory=False)
    assert result.result == "SUCCESS" and result.ticks == 4
    assert (4, "RUNNING", "INVALID") in waits


def test_fallback_with_memory_resumes_the_running_child(registry):
    result, waits = _goal_met_while_action_runs(registry, memory=True)
    assert result.result == "SUCCESS" and result.ticks == 11
    assert waits[-1] == (11, "RUNNING", "SUCCESS")


def test_fallback_tries_alternatives_in_order(registry):
    tree = make("F", ctl("F", "fallback", "a", "b", memory=True), leaf("a", "Wait", ticks=1, result="FAILURE"),
                leaf("b", "Wait", ticks=1))
    result, lines, _ = run(tree, registry)
    assert result.result == "SUCCESS" and result.ticks == 3
    assert changes(lines, "b") == [(2, "INVALID", "RUNNING"), (3, "RUNNING", "SUCCESS")]
    # A reactive fallback re-tries the failed first choice every tick, pre-empting the second:
    reactive = make("F", ctl("F", "fallback", "a", "b", memory=False), leaf("a", "Wait", ticks=1, result="FAILURE"),
                    leaf("b", "Wait", ticks=1))
    result, lines, _ = run(reactive, registry, max_ticks=20)
    assert result.stopped == "max-ticks"
    assert (3, "RUNNING", "INVALID") in changes(lines, "b")


def test_empty_free_sequence_succeeds_but_empty_action_list_fails(registry):
    assert run(make("R", ctl("R", "sequence")), registry)[0].result == "SUCCESS"
    result, _, _ = run(guided(), registry)
    assert result.result == "FAILURE"
    assert result.failure.kind == "goal" and result.failure.node == "S1"


# --- parallels ---------------------------------------------------------------------


def par(policy, *specs):
    children = [leaf(f"x{i}", "Wait", ticks=t, result=r) for i, (t, r) in enumerate(specs)]
    return make("P", ctl("P", "parallel", *[c.id for c in children], policy=policy), *children)


def test_parallel_all_waits_for_every_child(registry):
    result, _, _ = run(par("all", (1, "SUCCESS"), (3, "SUCCESS")), registry)
    assert result.result == "SUCCESS" and result.ticks == 4
    result, _, _ = run(par("all", (1, "FAILURE"), (3, "SUCCESS")), registry)
    assert result.result == "FAILURE" and result.ticks == 2


def test_parallel_one_succeeds_with_the_first_success(registry):
    result, lines, _ = run(par("one", (1, "SUCCESS"), (5, "SUCCESS")), registry)
    assert result.result == "SUCCESS" and result.ticks == 2
    assert changes(lines, "x1")[-1] == (2, "RUNNING", "INVALID")


def test_parallel_threshold(registry):
    result, lines, _ = run(par(2, (1, "SUCCESS"), (2, "FAILURE"), (3, "SUCCESS"), (9, "SUCCESS")), registry)
    assert result.result == "SUCCESS" and result.ticks == 4  # x0 at tick 2, x2 at tick 4
    assert changes(lines, "x3")[-1] == (4, "RUNNING", "INVALID")
    result, _, _ = run(par(2, (1, "FAILURE"), (2, "FAILURE"), (5, "SUCCESS")), registry)
    assert result.result == "FAILURE" and result.ticks == 3  # the second failure makes 2 successes impossible
    assert result.failure.node == "x0"


# --- decorators ---------------------------------------------------------------------


def deco(kind, child_result="SUCCESS", ticks=1, **params):
    return make("D", ctl("D", kind, "a", params=params), leaf("a", "Wait", ticks=ticks, result=child_result))


@pytest.mark.parametrize(
    "kind, child, expected",
    [
        ("inverter", "SUCCESS", "FAILURE"),
        ("inverter", "FAILURE", "SUCCESS"),
        ("success-is-failure", "SUCCESS", "FAILURE"),
        ("failure-is-success", "FAILURE", "SUCCESS"),
        ("running-is-failure", "SUCCESS", "FAILURE"),
        ("running-is-success", "FAILURE", "SUCCESS"),
    ],
)
def test_status_decorators(registry, kind, child, expected):
    result, _, _ = run(deco(kind, child), registry)
    assert result.result == expected
    if kind.startswith("running-is"):
        assert result.ticks == 1


@pytest.mark.parametrize("kind, child", [("success-is-running", "SUCCESS"), ("failure-is-running", "FAILURE")])
def test_decorators_that_keep_running(registry, kind, child):
    result, _, _ = run(deco(kind, child), registry, max_ticks=20)
    assert result.result == "FAILURE" and result.stopped == "max-ticks" and result.ticks == 20


def test_repeat_counts_successes(registry):
    result, lines, _ = run(deco("repeat", "SUCCESS", ticks=1, count=3), registry)
    assert result.result == "SUCCESS" and result.ticks == 6
    assert [c[2] for c in changes(lines, "a")].count("SUCCESS") == 3


def test_retry_counts_attempts(registry):
    result, lines, _ = run(deco("retry", "FAILURE", ticks=1, count=3), registry)
    assert result.result == "FAILURE" and result.ticks == 6
    assert result.failure.node == "a"


def test_timeout_counts_simulated_seconds(registry):
    result, lines, _ = run(deco("timeout", "SUCCESS", ticks=1000, duration=1.0), registry)
    assert result.result == "FAILURE"
    assert result.ticks == 31  # 30 Hz: 1.0 s simulated after the first tick
    assert abs(result.sim_time - 1.0) < 1e-9
    assert result.failure.node == "D" and "timed out" in result.failure.reason
    assert changes(lines, "a")[-1][2] == "INVALID"


def test_one_shot_runs_once_per_run(registry):
    # sequence(reactive)[ one-shot[Wait 2], Wait 3 ]: the one-shot is not redone when re-ticked
    tree = make(
        "S",
        ctl("S", "sequence", "O", "b", memory=False),
        ctl("O", "one-shot", "a"),
        leaf("a", "Wait", ticks=2),
        leaf("b", "Wait", ticks=3),
    )
    result, lines, compiled = run(tree, registry)
    assert result.result == "SUCCESS" and result.ticks == 6
    assert [c[2] for c in changes(lines, "a")] == ["RUNNING", "SUCCESS"]
    compiler.reset(compiled)
    world = NullWorld()
    again = engine.run(compiled, world, tracker=engine.Tracker(), max_ticks=100)
    assert again.ticks == 6  # re-armed between --repeat runs


def test_decorator_without_child_is_bad_input(registry):
    tree = make("R", ctl("R", "sequence", "D"), ctl("D", "inverter"))
    with pytest.raises(BtufError, match="has no child"):
        compiler.plan(tree, registry, "null")


# --- the guided structure -----------------------------------------------------------


def test_guided_success_and_the_goal_short_circuits(registry):
    tree = guided(conditions=[cond("c1", "done")], actions=[leaf("a1", "SetFact", fact="done", ticks=2)])
    result, lines, _ = run(tree, registry)
    assert result.result == "SUCCESS" and result.ticks == 3
    assert changes(lines, "I0") == []


def test_reset_success_reads_as_failure_and_reset_still_runs(registry):
    tree = guided(conditions=[cond("c1", "done")], actions=[leaf("a1", "Wait", ticks=1, result="FAILURE")])
    result, lines, _ = run(tree, registry)
    assert result.result == "FAILURE"
    assert changes(lines, "I0") == [(2, "INVALID", "SUCCESS")]
    assert result.failure.node == "a1" and result.failure.kind == "action"
    assert "scripted failure" in result.failure.reason


def test_running_reset_idler_is_not_preempted(registry):
    reset = Node("I0", "action", "Wait", params={"ticks": 3}, role="reset")
    tree = guided(conditions=[cond("c1", "done")], actions=[leaf("a1", "Wait", ticks=1, result="FAILURE")], reset=reset)
    result, lines, _ = run(tree, registry)
    assert result.result == "FAILURE" and result.ticks == 5
    assert changes(lines, "I0") == [(2, "INVALID", "RUNNING"), (5, "RUNNING", "SUCCESS")]
    assert [c for c in changes(lines, "a1")] == [(1, "INVALID", "RUNNING"), (2, "RUNNING", "FAILURE")]
    # Without memory on the root the behaviour pre-empts the reset and the tree loops.
    looping = guided(conditions=[cond("c1", "done")], actions=[leaf("a1", "Wait", ticks=1, result="FAILURE")],
                     reset=reset, root_memory=False)
    result, lines, _ = run(looping, registry, max_ticks=50)
    assert result.stopped == "max-ticks"
    assert (3, "RUNNING", "INVALID") in changes(lines, "I0")


def test_attached_alternative_rescues_the_run(registry):
    alt = Node("p1", "sequence", "alt", ("a9",), role="attached")
    tree = guided(actions=[leaf("a1", "Wait", result="FAILURE")], extra=[alt, leaf("a9", "Wait", ticks=2)])
    result, lines, _ = run(tree, registry)
    assert result.result == "SUCCESS"
    assert changes(lines, "I0") == []


def test_failure_blames_the_action_inside_a_chained_branch(registry):
    branch = Node("bc1", "fallback", "FactHolds", ("c2", "bs1"), role="chained")
    seq = Node("bs1", "sequence", "actions", ("a2", "a3"), role="actions")
    tree = guided(
        conditions=[cond("c1", "goal")],
        actions=[branch],
        extra=[seq, cond("c2", "mid"), leaf("a2", "Wait"), leaf("a3", "Wait", result="FAILURE")],
    )
    result, _, _ = run(tree, registry)
    assert result.failure.node == "a3"


# --- faults and limits --------------------------------------------------------------


def test_raising_skill_fails_its_node_and_the_run_ends_cleanly(registry):
    tree = guided(actions=[leaf("a1", "Raise", message="boom")])
    result, lines, compiled = run(tree, registry)
    assert result.result == "FAILURE"
    assert result.failure.node == "a1" and result.failure.kind == "error"
    assert "RuntimeError: boom" in result.failure.reason
    assert result.errors[0][0] == "a1" and "Traceback" in result.errors[0][2]
    assert changes(lines, "a1") == [(1, "INVALID", "FAILURE")]
    assert [line["message"] for line in lines if line["node"] == "a1"] == ["RuntimeError: boom"]


def test_max_ticks_stops_running_behaviours(registry):
    tree = guided(actions=[leaf("a1", "Wait", ticks=10_000)])
    result, lines, compiled = run(tree, registry, max_ticks=7)
    assert result.result == "FAILURE" and result.ticks == 7 and result.stopped == "max-ticks"
    assert result.failure.node == "a1" and "--max-ticks 7" in result.failure.reason
    assert all(b.status.value == "INVALID" for b in compiled.root.iterate())
    assert changes(lines, "a1")[-1] == (7, "RUNNING", "INVALID")


def test_timeout_in_simulated_seconds(registry):
    tree = guided(actions=[leaf("a1", "Wait", ticks=10_000)])
    result, _, _ = run(tree, registry, max_ticks=None, timeout=2.0)
    assert result.stopped == "timeout" and result.ticks == 60 and abs(result.sim_time - 2.0) < 1e-9


def test_simulator_that_dies_raises_simulator_error(registry):
    class Dying(NullWorld):
        def step(self):
            if self.steps == 2:
                raise OSError("physics server died")
            super().step()

    tree = guided(actions=[leaf("a1", "Wait", ticks=100)])
    with pytest.raises(SimulatorError, match="physics server died"):
        run(tree, registry, Dying())


def test_unknown_skill_is_bad_input(registry):
    tree = guided(actions=[leaf("a3", "NoSuchSkill")])
    with pytest.raises(BtufError, match="node a3 uses skill 'NoSuchSkill', which no installed plugin provides") as info:
        compiler.plan(tree, registry, "null")
    assert info.value.code == 2


def test_bad_parameter_is_bad_input(registry):
    tree = guided(actions=[leaf("a1", "Wait", speed=2)])
    with pytest.raises(BtufError, match="node a1: Wait has no parameter 'speed'"):
        compiler.plan(tree, registry, "null")


def test_trace_lines_have_the_documented_keys(registry):
    tree = guided(actions=[leaf("a1", "Wait", ticks=1)])
    _, lines, _ = run(tree, registry)
    assert lines
    for line in lines:
        assert set(line) == {"tick", "time", "node", "old", "new", "message"}
        assert line["old"] in ("SUCCESS", "FAILURE", "RUNNING", "INVALID")
        assert line["new"] != line["old"]
    assert {line["node"] for line in lines} <= set(tree.nodes)


# --- suggestions ---------------------------------------------------------------------


def test_suggestions_for_a_failed_action_whose_requirement_does_not_hold(registry):
    reg = with_fake_skills(registry)
    tree = guided(
        conditions=[Node("c1", "condition", "Reached")],
        actions=[leaf("a1", "SetFact", fact="Blocked", ticks=0), leaf("a2", "Reach")],
    )
    world = NullWorld()
    world.reset(None, 0)
    compiled = compiler.build(compiler.plan(tree, reg, "null"), world)
    seen = {}

    def on_failure(failure, _):
        suggest.evaluate_facts(compiled, reg, "null", world, failure)
        seen.update(failure.facts)

    result = engine.run(compiled, world, max_ticks=100, on_failure=on_failure)
    assert result.failure.node == "a2"
    assert seen == {"Blocked": True, "Clear": False}
    commands = [c for c, _ in suggest.suggest(tree, "t.toml", reg, "null", result.failure)]
    assert "btuf add-action t.toml FreeArm --at 1" in commands
    assert "btuf chain t.toml --replace a2 --condition Reached --action FreeArm --action Reach" in commands
    assert "btuf add-action t.toml RemoveObstacle --at 1" in commands


def test_suggestions_for_a_failed_goal_without_actions(registry):
    reg = with_fake_skills(registry)
    tree = guided(conditions=[Node("c1", "condition", "Reached")])
    world = NullWorld()
    world.reset(None, 0)
    compiled = compiler.build(compiler.plan(tree, reg, "null"), world)
    result = engine.run(compiled, world, max_ticks=100)
    assert result.failure.kind == "goal" and result.failure.node == "c1"
    commands = [c for c, _ in suggest.suggest(tree, "t.toml", reg, "null", result.failure)]
    assert commands == ["btuf add-action t.toml Reach"]


def with_fake_skills(registry):
    """The built-in registry plus skills with requires/achieves metadata (as a plugin declares them)."""
    import copy

    import py_trees

    from btuf_cli.api import Condition, Skill
    from btuf_cli.plugins.builtin_behaviours import FactHolds, SetFact
    from btuf_cli.plugins.registry import _entry_from_record

    class Reach(py_trees.behaviour.Behaviour):
        def __init__(self, world):
            super().__init__("Reach")
            self.world = world

        def update(self):
            if self.world.facts.get("Blocked") or not self.world.facts.get("Clear"):
                self.feedback_message = "the arm cannot get there"
                return py_trees.common.Status.FAILURE
            self.world.facts["Reached"] = True
            return py_trees.common.Status.SUCCESS

    reg = copy.copy(registry)
    reg.entries = {k: dict(v) for k, v in registry.entries.items()}
    records = [
        ("skills", Skill("Reach", "", Reach, simulators=("null",), requires=("!Blocked", "Clear"), achieves=("Reached",))),
        ("skills", Skill("FreeArm", "", lambda w: SetFact(w, "Blocked", False, 1), simulators=("null",), achieves=("!Blocked",))),
        ("skills", Skill("RemoveObstacle", "", lambda w: SetFact(w, "Clear", True, 1), simulators=("null",), achieves=("Clear",))),
    ] + [
        ("conditions", Condition(name, "", (lambda n: lambda w: FactHolds(w, n))(name), simulators=("null",)))
        for name in ("Blocked", "Clear", "Reached")
    ]
    for kind, record in records:
        reg.entries[kind][record.name] = [_entry_from_record(kind, "fake", record)]
    return reg
