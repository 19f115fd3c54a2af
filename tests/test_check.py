"""`btuf check`: every rule on a tree that breaks it and on one that does not, the plugins'
own declarations, ignoring findings, and the command line (exit codes, --json, --save)."""

from __future__ import annotations

import dataclasses
import json
import types

import pytest

import check_fixes
import fact_world
from btuf_cli.analysis import check
from btuf_cli import cli
from btuf_cli.document import edits, history, store
from btuf_cli.api import Condition, Param, Simulator, Skill, hookimpl
from btuf_cli.plugins.registry import load_registry
from btuf_testing import modules_loaded


def plugin(name, skills=(), conditions=(), simulators=()):
    module = types.ModuleType(name)

    def register_all(records):
        def hook(register):
            for record in records:
                register(record)
        return hookimpl(hook)

    module.btuf_register_skills = register_all(skills)
    module.btuf_register_conditions = register_all(conditions)
    module.btuf_register_simulators = register_all(simulators)
    return module


ATTIC = plugin(
    "attic",
    skills=[Skill("Idler", "Rest.", "x:y", simulators=("attic",)),
            Skill("Peek", "Look.", "x:y", simulators=("attic",), requires=("LightOn",)),
            Skill("Lamp", "Light.", "x:y", simulators=("attic",), achieves=("LightOn",))],
    conditions=[Condition("LightOn", "Light?", "x:y", simulators=("attic",))],
    simulators=[Simulator("attic", "A world that starts as it likes.", "x:y")],
)
ODD = plugin("odd", skills=[Skill("Fly", "Fly.", "x:y", simulators=("sky",)),
                            Skill("Polish", "Polish.", "x:y", simulators=("null",), requires=("BoxOpn",)),
                            Skill("Twin", "One twin.", "x:y", simulators=("null",))])
EVEN = plugin("even", skills=[Skill("Twin", "The other twin.", "x:y", simulators=("null",))])


@pytest.fixture(scope="module")
def registry():
    return load_registry(no_plugins=True, extra=[("facts", fact_world), ("attic", ATTIC), ("odd", ODD),
                                                 ("even", EVEN)])


def guided(*steps, goals=(), name="t"):
    """A guided tree: goal checks, then steps: a skill, (skill, params), ("chain", fact, [skills])
    or ("check", fact) for a condition in the action list."""
    tree = edits.new_guided(name)
    for goal in goals:
        tree, _ = edits.add_leaf(tree, "condition", goal)
    for step in steps:
        if isinstance(step, str):
            tree, _ = edits.add_leaf(tree, "action", step)
        elif step[0] == "chain":
            tree, _ = edits.chain(tree, step[1], [(s, {}) for s in step[2]])
        elif step[0] == "check":
            tree, _ = edits.add_leaf(tree, "condition", step[1], into="S1")
        else:
            tree, _ = edits.add_leaf(tree, "action", step[0], step[1])
    return tree


def free(kind="sequence", *leaves, memory=None, policy=None, decorator=None):
    """A free tree with one control node under the root, holding ``leaves`` (skill or fact?)."""
    tree = edits.new_free("f")
    if decorator:
        tree, (node,) = edits.add_node(tree, decorator, into="R0")
    else:
        tree, (node,) = edits.add_node(tree, kind, into="R0", memory=memory, policy=policy)
    for leaf in leaves:
        what = "condition" if leaf.endswith("?") else "action"
        tree, _ = edits.add_leaf(tree, what, leaf.rstrip("?"), into=node)
    return tree


def findings(tree, registry, simulator="null", **options):
    return check.check(tree, registry, simulator, **options).findings


def rules_of(tree, registry, simulator="null", **options):
    return {f.rule for f in findings(tree, registry, simulator, **options)}


# rule → (a tree that breaks it, a tree that does not, simulator)
CASES = {
    "precondition": (guided("UnlockDoor", goals=["DoorOpen"]), guided("FetchKey", "UnlockDoor", goals=["DoorOpen"])),
    "violated-subgoal": (guided("FetchKey", "UnlockDoor", "UnlockDoor"),
                         guided("FetchKey", "UnlockDoor", "FetchKey", "UnlockDoor")),
    "assumption": (guided("Peek"), guided(("chain", "LightOn", ["Lamp"]), "Peek"), "attic"),
    "branch-cannot-succeed": (guided(("chain", "BoxOpen", ["OpenBox"]), "FetchKey"),
                              guided("FetchKey", "UnlockDoor", "SwitchLightOn", ("chain", "BoxOpen", ["OpenBox"]))),
    "always-holds": (None, None),  # built below
    "never-runs": (guided(("check", "DoorOpen"), "FetchKey"), guided("FetchKey", ("check", "HasKey"), "UnlockDoor")),
    "cannot-succeed": (guided(("check", "DoorOpen"), "FetchKey"), guided("FetchKey")),
    "goal-unachieved": (guided("FetchKey", goals=["LightOn"]), guided("FetchKey", goals=["HasKey"])),
    "no-goal": (guided("FetchKey"), guided("FetchKey", goals=["HasKey"])),
    "reactive-retry": (free("fallback", "FetchKey", "UnlockDoor", memory=False),
                       free("fallback", "FetchKey", "UnlockDoor", memory=True)),
    "reactive-restart": (free("sequence", "FetchKey", "UnlockDoor", memory=False),
                         free("sequence", "FetchKey", "UnlockDoor", memory=True)),
    "self-preempt": (free("sequence", "FetchKey", memory=True), None),  # built below
    "parallel-threshold": (free("parallel", "FetchKey", "Rest", policy="3"), free("parallel", "FetchKey", "Rest",
                                                                                   policy="2")),
    "decorator-empty": (free(decorator="inverter"), free("sequence", "Rest", decorator="inverter")),
    "empty-actions": (guided(goals=["HasKey"]), guided("FetchKey", goals=["HasKey"])),
    "unknown-leaf": (guided("Teleport"), guided("FetchKey")),
    "wrong-simulator": (guided("Fly"), guided("FetchKey")),
    "ambiguous": (guided("Twin"), guided("odd:Twin")),
    "bad-param": (guided(("FetchKey", {"ticks": 0})), guided(("FetchKey", {"ticks": 2}))),
    "unknown-fact": (guided("Polish"), guided("FetchKey")),
    "ignore-list": (dataclasses.replace(guided("FetchKey"), ignore=("no-such-rule",)),
                    dataclasses.replace(guided("FetchKey"), ignore=("no-goal",))),
}


def _self_preempt_trees():
    """UnlockDoor gives up HasKey: a reactive sequence that checks HasKey? above it stops it mid-way."""
    def build(memory):
        tree = edits.new_free("f")
        tree, (seq,) = edits.add_node(tree, "sequence", into="R0", memory=memory)
        tree, _ = edits.add_leaf(tree, "action", "FetchKey", into="R0", at=0)
        tree, _ = edits.add_leaf(tree, "condition", "HasKey", into=seq)
        tree, _ = edits.add_leaf(tree, "action", "UnlockDoor", into=seq)
        return tree
    return build(False), build(True)


CASES["self-preempt"] = _self_preempt_trees()


def _always_holds_trees():
    """A fallback that checks HasKey? before UnlockDoor: after FetchKey it always holds."""
    def build(first):
        tree = edits.new_free("f")
        if first:
            tree, _ = edits.add_leaf(tree, "action", first, into="R0")
        tree, (fallback,) = edits.add_node(tree, "fallback", into="R0", memory=True)
        tree, _ = edits.add_leaf(tree, "condition", "HasKey", into=fallback)
        tree, _ = edits.add_leaf(tree, "action", "FetchKey", into=fallback)
        return tree
    return build("FetchKey"), build(None)


CASES["always-holds"] = _always_holds_trees()


def test_every_rule_has_a_case():
    assert set(CASES) == set(check.RULES)


@pytest.mark.parametrize("rule", sorted(CASES))
def test_rule_finds_the_mistake_and_only_the_mistake(rule, registry):
    bad, good, *simulator = CASES[rule]
    simulator = simulator[0] if simulator else "null"
    found = [f for f in findings(bad, registry, simulator) if f.rule == rule]
    assert found, [f.line() for f in findings(bad, registry, simulator)]
    assert all(f.severity == check.RULES[rule][0] for f in found)
    assert rule not in rules_of(good, registry, simulator), [f.line() for f in findings(good, registry, simulator)]


@pytest.mark.parametrize("rule", sorted(CASES))
def test_every_fix_of_a_rule_makes_its_finding_go_away_without_a_new_error(rule, registry):
    bad, _, *simulator = CASES[rule]
    simulator = simulator[0] if simulator else "null"
    before = check.check(bad, registry, simulator)
    tried = 0
    for finding in before.findings:
        for fix in (f for f in finding.fixes if check_fixes.TEMPLATE not in f):
            after = check.check(check_fixes.apply(bad, fix), registry, simulator)
            assert not check_fixes.fixed(bad, before, after, finding), (finding.line(), fix, [f.line() for f in after.findings])
            tried += 1
    assert tried or not any(check_fixes.TEMPLATE not in fix for f in before.findings for fix in f.fixes)


def test_precondition_names_the_missing_step_as_the_fix(registry):
    (finding,) = [f for f in findings(CASES["precondition"][0], registry) if f.rule == "precondition"]
    assert finding.node == "a1" and "HasKey" in finding.message
    assert finding.fixes[0] == "btuf add-action TREE FetchKey --at 0"  # never holds: add what achieves it
    assert "btuf chain TREE --at 0 --condition HasKey --action FetchKey" in finding.fixes


def test_violated_subgoal_names_the_violator_and_the_victim(registry):
    (finding,) = [f for f in findings(CASES["violated-subgoal"][0], registry) if f.rule == "violated-subgoal"]
    assert finding.node == "a2" and finding.related == ("a3",) and "HasKey" in finding.message


def test_assumption_fix_is_backward_chaining(registry):
    (finding,) = [f for f in findings(CASES["assumption"][0], registry, "attic") if f.rule == "assumption"]
    assert finding.fixes[0] == "btuf chain TREE --at 0 --condition LightOn --action Lamp"


def test_a_guard_that_always_holds_is_a_note_that_keeps_it(registry):
    """A chained branch's condition is the tree's robustness: where an earlier action (or the
    scene) makes it hold, it is redundant here, not a mistake; removing it is never proposed."""
    tree = guided("FetchKey", ("chain", "HasKey", ["FetchKey"]))
    (finding,) = [f for f in findings(tree, registry) if f.rule == "always-holds"]
    assert finding.severity == "note" and finding.node == "bc1" and finding.fixes == ()
    assert "keeps the tree robust where FetchKey fails to achieve it" in finding.why


def test_a_superfluous_branch_is_removed(registry):
    tree = guided(("chain", "BoxOpen", ["OpenBox"]), "FetchKey", "UnlockDoor", "SwitchLightOn", "OpenBox")
    (finding,) = [f for f in findings(tree, registry) if f.rule == "branch-cannot-succeed"]
    assert finding.fixes[0] == "btuf remove TREE bc1" and "achieves BoxOpen later anyway" in finding.why
    assert "precondition" not in rules_of(tree, registry)  # the branch's finding says it once


def test_no_goal_proposes_what_the_last_action_achieves(registry):
    tree = guided("FetchKey", "UnlockDoor", "SwitchLightOn")
    (finding,) = [f for f in findings(tree, registry) if f.rule == "no-goal"]
    assert finding.fixes[0] == "btuf add-condition TREE LightOn"
    assert "btuf add-condition TREE DoorOpen" in finding.fixes and not any("HasKey" in f for f in finding.fixes)


def test_a_goal_check_that_pre_empts_is_followed(registry):
    """The goal fallback re-checks DoorOpen? before SwitchLightOn's second tick: it holds, so the
    run ends there and OpenBox (which would fail) never runs - no precondition error."""
    tree = guided("FetchKey", "UnlockDoor", "SwitchLightOn", "FindToy", goals=["DoorOpen"])
    found = findings(tree, registry)
    assert not [f for f in found if f.severity == "error"], [f.line() for f in found]
    assert [f.node for f in found if f.rule == "never-runs"] == ["a4"]


def test_ignore_by_rule_by_node_and_in_the_file(registry):
    tree = free("fallback", "UnlockDoor", "SwitchLightOn", memory=True)
    assert [f.node for f in findings(tree, registry) if f.rule == "precondition"] == ["a1", "a2"]
    report = check.check(tree, registry, "null", ignore=("precondition@a1",))
    assert [f.node for f in report.findings if f.rule == "precondition"] == ["a2"] and report.ignored == 1
    kept = dataclasses.replace(tree, ignore=("precondition",))
    assert rules_of(kept, registry) == {"cannot-succeed"}  # the tree still cannot succeed
    stale = dataclasses.replace(tree, ignore=("precondition@a9",))
    assert any(f.rule == "ignore-list" and "a9" in f.message for f in findings(stale, registry))
    with pytest.raises(check.BtufError, match="did you mean precondition"):
        check.parse_ignore(["precondtion"])


def test_start_facts_of_scenes_and_simulators():
    registry = load_registry(no_plugins=True)  # the null world is closed: nothing holds at the start
    assert check.start_facts(registry, "null", None) == ({}, True)


def test_findings_come_in_tick_order_with_one_line_each(registry):
    tree = guided("UnlockDoor", "Teleport", goals=["ToyFound"])
    found = findings(tree, registry)
    order = [n.id for n, _ in tree.walk()]
    assert [order.index(f.node) for f in found if f.node] == sorted(order.index(f.node) for f in found if f.node)
    assert all("\n" not in f.line() for f in found)


def test_deep_and_big_trees_are_checked(registry):
    tree = guided("FetchKey")
    for _ in range(300):  # each branch inside the one before: 1,200 levels deep
        target = [n.id for n in tree.nodes.values() if n.role == "chained"]
        tree, _ = edits.chain(tree, "HasKey", [("FetchKey", {})], into=target[-1] if target else None)
    assert tree.depth() > 600
    assert {f.rule for f in findings(tree, registry)} == {"always-holds", "no-goal"}


# --- the plugins' own declarations ----------------------------------------------------


def test_plugins_check_clean_on_what_is_installed(registry):
    assert check.check_plugins(load_registry(no_plugins=True, extra=[("facts", fact_world)])) == []


@pytest.mark.parametrize("record, rule", [
    (Skill("Mop", "Mop.", "x:y", simulators=("null",), requires=("FloorWett",)), "unknown-fact"),
    (Skill("Mop", "Mop.", "x:y", simulators=("null",), params=(Param("speed", default=1.0),)), "untyped-param"),
    (Skill("Mop", "Mop.", "x:y", simulators=("null",), params=(Param("n", int, 0, min=1),)), "param-default"),
    (Skill("Mop", "Mop.", "x:y", simulators=("null",), achieves=("HasKey",), violates=("HasKey",)), "fact-conflict"),
    (Skill("Mop", "Mop.", "x:y", simulators=("mars",)), "unknown-simulator"),
    (Simulator("moon", "No Idler here.", "x:y"), "no-idler"),
])
def test_plugins_check_finds_bad_declarations(record, rule):
    kind = "simulators" if isinstance(record, Simulator) else "skills"
    bad = plugin("bad", **{kind: [record]})
    found = check.check_plugins(load_registry(no_plugins=True, extra=[("facts", fact_world), ("bad", bad)]))
    assert [f.rule for f in found] == [rule], [f.line() for f in found]
    assert found[0].severity == check.PLUGIN_RULES[rule][0]


def test_plugins_check_reports_a_broken_plugin():
    broken = types.ModuleType("broken")

    def btuf_register_skills(register):
        raise RuntimeError("boom")

    broken.btuf_register_skills = hookimpl(btuf_register_skills)
    found = check.check_plugins(load_registry(no_plugins=True, extra=[("broken", broken)]))
    assert [f.rule for f in found] == ["broken-plugin"] and "boom" in found[0].why


def test_param_declarations_are_checked_when_registered():
    with pytest.raises(TypeError, match="choice 3 is not a str"):
        Param("mode", str, "a", choices=("a", 3))
    with pytest.raises(TypeError, match="min is for int and float"):
        Param("name", str, "x", min=1)
    with pytest.raises(TypeError, match="above max"):
        Param("n", int, 1, min=5, max=2)


# --- the command line ------------------------------------------------------------------


def btuf(capsys, *args):
    code = cli.run([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_check_command_exit_codes_and_lines(tmp_path, capsys):
    path = tmp_path / "t.toml"
    store.write_atomic(path, store.dumps(guided("Wait", ("Wait", {"ticks": 2}))))
    code, out, err = btuf(capsys, "check", path, "--simulator", "null")
    assert code == 0 and out == ""
    assert err.splitlines()[0].startswith("warning F0 [no-goal] F0 has no goal condition")
    assert err.splitlines()[-1] == f"{path}: 0 errors, 1 warning, 0 notes (null)"
    assert btuf(capsys, "check", path, "--simulator", "null", "--strict")[0] == 1
    assert btuf(capsys, "check", path, "--simulator", "null", "--strict", "--ignore", "no-goal")[0] == 0
    store.write_atomic(path, store.dumps(guided("Teleport")))
    code, out, err = btuf(capsys, "check", path, "--simulator", "null")
    assert code == 1 and "error a1 [unknown-leaf]" in err


@pytest.mark.parametrize("args, message", [
    (["nowhere.toml"], "no such file"),
    (["t.toml", "--simulator", "mars"], "unknown simulator 'mars'"),
    (["t.toml", "--ignore", "precondtion"], "did you mean precondition"),
    (["t.toml", "--scene", "atlantis"], "unknown scene 'atlantis'"),
    (["t.toml", "--save"], "--save records --ignore entries"),
    (["t.toml", "--save", "--ignore", "no-goal@a9"], "no node 'a9'"),
])
def test_check_command_bad_input(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    store.write_atomic(tmp_path / "t.toml", store.dumps(guided("Wait")))
    before = (tmp_path / "t.toml").read_bytes()
    code, out, err = btuf(capsys, "check", *args)
    assert code == 2 and out == "" and err.count("\n") == 1 and err.startswith("btuf: error: ") and message in err
    assert (tmp_path / "t.toml").read_bytes() == before


def test_check_json(tmp_path, capsys):
    path = tmp_path / "t.toml"
    store.write_atomic(path, store.dumps(guided("Wait", goals=["FactHolds"])))
    code, out, err = btuf(capsys, "check", path, "--simulator", "null", "--json")
    data = json.loads(out)
    assert code == 0 and err == ""
    assert data["simulator"] == "null" and data["errors"] == 0 and data["findings"] == [] and data["ignored"] == 0


def test_save_records_ignores_as_an_undoable_edit(tmp_path, capsys):
    path = tmp_path / "t.toml"
    assert btuf(capsys, "new", path)[0] == 0
    assert btuf(capsys, "add-action", path, "Wait")[0] == 0
    before = path.read_bytes()
    code, out, err = btuf(capsys, "check", path, "--simulator", "null", "--ignore", "no-goal@F0", "--save")
    assert code == 0 and "[no-goal]" not in err
    assert store.load(path).ignore == ("no-goal@F0",)
    assert '[check]\nignore = [\n    "no-goal@F0",\n]\n' in path.read_text()
    assert "check" in history.entries(path)[-1]["command"]
    assert btuf(capsys, "check", path, "--simulator", "null")[2].count("[no-goal]") == 0
    assert btuf(capsys, "undo", path)[0] == 0 and path.read_bytes() == before


def test_plugins_check_command(capsys):
    code, out, err = btuf(capsys, "plugins", "--check")
    assert code == 0 and out == "" and "0 errors, 0 warnings" in err
    code, out, _ = btuf(capsys, "plugins", "--check", "--json")
    assert code == 0 and json.loads(out) == {"errors": 0, "warnings": 0, "findings": []}


def test_run_prints_check_errors_as_warnings_and_still_runs(tmp_path, capsys, monkeypatch):
    from btuf_cli.plugins import registry as plugins

    monkeypatch.setattr(plugins, "BUILTIN_PLUGINS", plugins.BUILTIN_PLUGINS + (("facts", "fact_world"),))
    path = tmp_path / "t.toml"
    store.write_atomic(path, store.dumps(guided("UnlockDoor", goals=["DoorOpen"])))
    code, out, err = btuf(capsys, "run", path, "--simulator", "null", "--json")
    assert code == 1 and json.loads(out)["failed_node"] == "a1"  # it ran, and failed where the check said
    assert err.splitlines()[0] == (f"btuf: warning: check: a1 [precondition] UnlockDoor needs HasKey, which does "
                                   f"not hold here: the run starts without it and nothing before it achieves it; "
                                   f"fix: btuf add-action {path} FetchKey --at 0")
    store.write_atomic(path, store.dumps(guided("FetchKey", "UnlockDoor", goals=["DoorOpen"])))
    code, out, err = btuf(capsys, "run", path, "--simulator", "null")
    assert code == 0 and "check" not in err


# --- parameters: choices and bounds at edit time -------------------------------------


def test_parameter_choices_and_bounds_are_checked_when_editing(tmp_path, capsys):
    path = tmp_path / "t.toml"
    btuf(capsys, "new", path)
    before = path.read_bytes()
    code, _, err = btuf(capsys, "add-action", path, "Wait", "--param", "result=MAYBE")
    assert code == 2 and "parameter 'result' must be one of SUCCESS, FAILURE, not MAYBE" in err
    code, _, err = btuf(capsys, "add-action", path, "Wait", "--param", "ticks=-1")
    assert code == 2 and "parameter 'ticks' must be at least 0, not -1" in err
    assert path.read_bytes() == before
    assert btuf(capsys, "add-action", path, "Wait", "--param", "result=FAILURE", "--param", "ticks=0")[0] == 0


def test_skills_show_choices_and_bounds(capsys):
    code, out, _ = btuf(capsys, "skills", "--simulator", "null")
    assert code == 0
    assert "result: str = 'SUCCESS' (one of SUCCESS, FAILURE)" in out and "ticks: int = 1 (at least 0)" in out
    code, out, _ = btuf(capsys, "skills", "--json", "--simulator", "null")
    wait = next(a for a in json.loads(out)["actions"] if a["name"] == "Wait")
    assert {p["name"]: (p.get("choices"), p.get("min")) for p in wait["params"]} == {
        "ticks": (None, 0), "result": (["SUCCESS", "FAILURE"], None)}


# --- the tree file --------------------------------------------------------------------

OLD_FILE = """\
# A btuf behaviour tree. Edit it with btuf commands; `btuf show` prints it.
format = 1
name = "t"
structure = "free"
root = "R0"

[counters]
a = 1

[nodes.R0]
kind = "sequence"
name = "sequence"
memory = true
children = [
    "a1",
]

[nodes.a1]
kind = "action"
name = "Wait"
"""


def test_files_without_check_keep_every_byte_and_with_it_round_trip():
    tree = store.loads(OLD_FILE)
    assert tree.ignore == () and store.dumps(tree) == OLD_FILE
    kept = dataclasses.replace(tree, ignore=("no-goal", "precondition@a1"))
    text = store.dumps(kept)
    assert text.index("[check]") < text.index("[counters]") and store.loads(text) == kept
    assert store.dumps(store.loads(text)) == text


@pytest.mark.parametrize("table, message", [
    ('check = 3', "'check' must be a table"),
    ('[check]\nskip = []', "check: unknown key 'skip'"),
    ('[check]\nignore = ["Bad Rule"]', "check.ignore must list rule ids"),
])
def test_bad_check_tables_are_one_line_errors(table, message):
    text = OLD_FILE.replace('[counters]', table + '\n\n[counters]', 1)
    with pytest.raises(check.BtufError, match=message):
        store.loads(text)


def test_check_imports_nothing_heavy(tmp_path):
    store.write_atomic(tmp_path / "t.toml", store.dumps(guided("Wait")))
    proc, loaded, _ = modules_loaded(["check", "t.toml", "--simulator", "null"], tmp_path,
                                     ("py_trees", "pybullet", "numpy", "graphviz", "rich", "btuf_cli.running.compile"))
    assert proc.returncode == 0, proc.stderr
    assert loaded == []


def _reactive_chain_then(later):
    """A reactive sequence: the chained branch HasKey? ← FetchKey, then ``later``."""
    tree = edits.new_free("f")
    tree, (seq,) = edits.add_node(tree, "sequence", into="R0", memory=False)
    tree, _ = edits.chain(tree, "HasKey", [("FetchKey", {})], into=seq)
    tree, _ = edits.add_leaf(tree, "action", later, into=seq)
    return tree, seq


def test_a_chained_branch_in_a_reactive_sequence_restarts_only_when_a_later_action_undoes_it(registry):
    """Backward chaining wants reactive sequences: a chained branch re-ticked while its
    condition holds runs nothing. SwitchLightOn leaves HasKey alone; UnlockDoor gives it up,
    so the branch fetches the key again while the door is being unlocked."""
    calm, seq = _reactive_chain_then("SwitchLightOn")
    assert "reactive-restart" not in rules_of(calm, registry)
    restarting, seq = _reactive_chain_then("UnlockDoor")
    found = [f for f in findings(restarting, registry) if f.rule == "reactive-restart"]
    assert [f.node for f in found] == [seq]
    assert "re-checks HasKey?" in found[0].why and "makes it stop holding" in found[0].why


def test_settings_and_parameters_are_fixed_in_place_with_set(registry):
    """A fallback without memory gets it, a bad parameter goes back to its default: `btuf set`."""
    from btuf_cli.document import adapt

    for rule, node in (("reactive-retry", "fb1"), ("reactive-restart", "sq1")):
        tree = CASES[rule][0]
        assert [f.fixes[-1] for f in findings(tree, registry) if f.rule == rule] == [f"btuf set TREE {node} --memory"]
        fixed, _ = adapt.configure(tree, node, {}, (), {"memory": True})
        assert rule not in rules_of(fixed, registry)


def test_a_restarting_action_is_first_guarded_by_what_it_achieves(registry):
    """Backward chaining's own fix: the earlier action in a branch of its postcondition, so a
    re-tick finds the condition holding and the list stays reactive."""
    tree = free("sequence", "UnlockDoor", "SwitchLightOn", memory=False)
    (finding,) = [f for f in findings(tree, registry) if f.rule == "reactive-restart"]
    assert finding.fixes == ("btuf chain TREE --replace a1 --condition DoorOpen --action UnlockDoor",
                             "btuf set TREE sq1 --memory")
    guarded, _ = edits.chain(tree, "DoorOpen", [("UnlockDoor", {})], replace_target="a1")
    assert "reactive-restart" not in rules_of(guarded, registry)
    # Not where the later action undoes it: UnlockDoor uses up the key FetchKey brings.
    (finding,) = [f for f in findings(CASES["reactive-restart"][0], registry) if f.rule == "reactive-restart"]
    assert finding.fixes == ("btuf set TREE sq1 --memory",)
    tree = guided(("FetchKey", {"ticks": 0, "nope": 1}))
    bad = [f for f in findings(tree, registry) if f.rule == "bad-param"]
    assert [f.fixes for f in bad] == [("btuf set TREE a1 --unset nope", "btuf set TREE a1 --unset ticks")]
    for fix in bad[0].fixes:  # each of them really is a fix
        key = fix.split()[-1]
        fixed = dataclasses.replace(tree, nodes={**tree.nodes, "a1": dataclasses.replace(
            tree.nodes["a1"], params={k: v for k, v in tree.nodes["a1"].params.items() if k != key})})
        still = [f for f in findings(fixed, registry) if f.rule == "bad-param"]
        assert len(still) == 1 and key not in still[0].fixes[0]
