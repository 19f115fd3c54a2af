"""Adapting a tree without starting over: `move`, `set`, `replace`, `redo`; ids that never
come back; `log` lines that replay exactly."""

from __future__ import annotations

import json
import os
import subprocess

import pytest

from btuf_cli.document import adapt, edits, history, store
from btuf_cli.errors import BtufError
from btuf_cli.document.model import validate
from btuf_testing import btuf_executable, replay_log, run_btuf


def children(tree, node_id):
    return list(tree.nodes[node_id].children)


@pytest.fixture
def built():
    """A guided tree with a goal, three actions, a chained branch and a free sequence."""
    tree = edits.new_guided("t")
    tree, _ = edits.add_leaf(tree, "condition", "FactHolds")  # c1
    for name in ("Wait", "SetFact", "Raise"):  # a1 a2 a3
        tree, _ = edits.add_leaf(tree, "action", name)
    tree, _ = edits.chain(tree, "FactHolds", [("Wait", {})])  # bc1 c2 bs1 a4
    tree, _ = edits.add_node(tree, "sequence")  # sq1
    return tree


# --- move: the pure operation --------------------------------------------------------


def test_move_within_its_list_counts_positions_without_the_node(built):
    tree, created = adapt.move(built, "a3", at=0)
    assert created == [] and children(tree, "S1") == ["a3", "a1", "a2", "bc1", "sq1"]
    tree, _ = adapt.move(built, "a1", at=4)  # the last position of five, counted without a1
    assert children(tree, "S1") == ["a2", "a3", "bc1", "sq1", "a1"]
    assert tree.nodes["a1"] == built.nodes["a1"] and tree.counters == built.counters
    validate(tree)


def test_move_a_branch_into_another_parent_keeps_every_id(built):
    tree, _ = adapt.move(built, "bc1", into="sq1")
    assert children(tree, "sq1") == ["bc1"] and "bc1" not in children(tree, "S1")
    assert {n for n in tree.nodes} == {n for n in built.nodes}
    assert children(tree, "bc1") == ["c2", "bs1"] and children(tree, "bs1") == ["a4"]
    tree, _ = adapt.move(tree, "a1", into="bc1", at=0)  # into a chained branch: into its actions
    assert children(tree, "bs1") == ["a1", "a4"]
    tree, _ = adapt.move(tree, "c1", into="bc1")  # a condition goes before the branch's actions
    assert children(tree, "bc1") == ["c2", "c1", "bs1"] and children(tree, "F0") == ["S1"]
    validate(tree)


def test_move_a_condition_stays_before_the_actions(built):
    tree, _ = edits.add_leaf(built, "condition", "FactHolds")  # c3
    tree, _ = adapt.move(tree, "c3", at=0)
    assert children(tree, "F0") == ["c3", "c1", "S1"]
    with pytest.raises(BtufError, match="out of range: F0 takes positions 0 to 1"):
        adapt.move(tree, "c3", at=2)


def test_move_an_attached_branch_among_the_alternatives(built):
    other = edits.new_guided("o")
    other, _ = edits.add_leaf(other, "action", "Wait")
    tree, _ = edits.attach(built, other, "one", "o.toml")
    tree, _ = edits.attach(tree, other, "two", "o.toml")
    assert children(tree, "R0") == ["S0", "p1", "p2", "I0"]
    moved, _ = adapt.move(tree, "p2", at=0)
    assert children(moved, "R0") == ["S0", "p2", "p1", "I0"]
    inside, _ = adapt.move(tree, "p1", into="sq1")
    back, _ = adapt.move(inside, "p1", into="R0", at=1)
    assert children(back, "R0") == ["S0", "p2", "p1", "I0"] and children(back, "sq1") == []
    with pytest.raises(BtufError, match="out of range"):
        adapt.move(tree, "p1", at=2)  # not after the reset Idler


@pytest.mark.parametrize("args, message", [
    (("S1",), "part of the guided structure"),
    (("I0",), "part of the guided structure"),
    (("bs1",), "move the branch bc1 instead"),
    (("R0",), "is the root"),
    (("a1",), "say where"),
    (("a9",), "no node 'a9'"),
    (("bc1", None, "a4"), "inside it"),
    (("bc1", None, "bc1"), "into itself"),
    (("a1", 5), "out of range: S1 takes positions 0 to 4"),
    (("a1", -1), "out of range"),
    (("a1", None, "a2"), "needs a control node"),
    (("a1", None, "I1"), "I1 is the idle action; --in needs a control node"),
    (("a1", None, "a2"), "a2 is an action; --in needs a control node"),
])
def test_bad_moves(built, args, message):
    target, at, into = (*args, None, None)[:3]
    with pytest.raises(BtufError, match=message):
        adapt.move(built, target, at, into)


def test_a_decorator_takes_back_its_own_child_but_no_second(built):
    tree, _ = edits.add_node(built, "inverter")  # d1
    tree, _ = adapt.move(tree, "a1", into="d1")
    same, _ = adapt.move(tree, "a1", into="d1")
    assert children(same, "d1") == ["a1"]
    with pytest.raises(BtufError, match="already has its one child"):
        adapt.move(tree, "a2", into="d1")


def test_move_in_a_free_tree(tmp_path):
    tree = edits.new_free("f", "fallback")
    tree, _ = edits.add_node(tree, "sequence", "R0")  # sq1
    tree, _ = edits.add_node(tree, "parallel", "R0")  # pl1
    tree, _ = edits.add_leaf(tree, "action", "Wait", into="sq1")
    tree, _ = adapt.move(tree, "a1", into="pl1")
    tree, _ = adapt.move(tree, "pl1", at=0)
    assert children(tree, "R0") == ["pl1", "sq1"] and children(tree, "pl1") == ["a1"]
    tree, _ = adapt.move(tree, "sq1", into="pl1", at=0)
    assert children(tree, "pl1") == ["sq1", "a1"]


# --- set and replace: the pure operations -------------------------------------------------


def test_set_changes_params_and_settings_in_place(built):
    tree, _ = adapt.configure(built, "a1", {"ticks": "3", "result": "FAILURE"})
    assert tree.nodes["a1"].params == {"ticks": 3, "result": "FAILURE"}
    tree, _ = adapt.configure(tree, "a1", {}, ["ticks"])
    assert tree.nodes["a1"].params == {"result": "FAILURE"}
    tree, _ = adapt.configure(tree, "sq1", {}, (), {"label": "grip", "memory": False})
    assert (tree.nodes["sq1"].name, tree.nodes["sq1"].memory) == ("grip", False)
    tree, _ = adapt.configure(tree, "sq1", {"label": "3"}, ["memory"])  # a label is text, typed or not
    assert (tree.nodes["sq1"].name, tree.nodes["sq1"].memory) == ("3", None)
    tree, _ = adapt.configure(tree, "sq1", {}, ["label"])
    assert tree.nodes["sq1"].name == "sequence"
    tree, _ = adapt.configure(tree, "bc1", {"label": "x"}, ())
    tree, _ = adapt.configure(tree, "bc1", {}, ["label"])
    assert tree.nodes["bc1"].name == "FactHolds"  # a chained branch is named after its condition
    tree, _ = adapt.configure(tree, "S1", {"memory": "false"})
    assert tree.nodes["S1"].memory is False and not tree.nodes["S1"].keeps_memory
    assert set(tree.nodes) == set(built.nodes) and tree.counters == built.counters


def test_set_decorators_and_parallels(built):
    tree, _ = edits.add_node(built, "retry", params={"count": 2})  # d1
    tree, _ = edits.add_node(tree, "parallel", policy="one")  # pl1
    tree, _ = adapt.configure(tree, "d1", {"count": "5"}, (), {"label": "again"})
    assert tree.nodes["d1"].params == {"count": 5} and tree.nodes["d1"].label == "again"
    tree, _ = adapt.configure(tree, "pl1", {}, (), {"policy": "2"})
    assert tree.nodes["pl1"].policy == 2
    tree, _ = adapt.configure(tree, "pl1", {}, ["policy"])
    assert tree.nodes["pl1"].policy == "all"
    with pytest.raises(BtufError, match="needs --count"):
        adapt.configure(tree, "d1", {}, ["count"])
    with pytest.raises(BtufError, match="count must be a whole number"):
        adapt.configure(tree, "d1", {"count": "0"})
    with pytest.raises(BtufError, match="settings are label, count, not 'duration'"):
        adapt.configure(tree, "d1", {}, (), {"duration": 2.0})
    with pytest.raises(BtufError, match="settings are label, policy, not 'memory'"):
        adapt.configure(tree, "pl1", {"memory": "true"})
    with pytest.raises(BtufError, match="--policy must be"):
        adapt.configure(tree, "pl1", {"policy": "most"})


def test_set_the_tree_itself(built):
    tree, _ = adapt.configure(built, "tree", {"name": "renamed"})
    assert tree.name == "renamed" and tree.nodes == built.nodes
    with pytest.raises(BtufError, match="settings are name, require-goal, not 'colour'"):
        adapt.configure(built, "tree", {"colour": "red"})
    required, _ = adapt.configure(built, "tree", {"require-goal": "true"})
    assert required.require_goal is True
    assert adapt.configure(required, "tree", {"require-goal": "on"})[0] is required  # already on: no edit
    assert adapt.configure(required, "tree", {}, ("require-goal",))[0].require_goal is None
    with pytest.raises(BtufError, match="control character"):
        adapt.configure(built, "tree", {"name": "a\x1bb"})


@pytest.mark.parametrize("args, message", [
    (("a1", {}, ()), "nothing to set"),
    (("a1", {"ticks": "2"}, ["ticks"]), "both set and unset"),
    (("a1", {}, (), {"label": "x"}), "--label is for control nodes"),
    (("sq1", {"ticks": "2"}), "settings are label, memory, not 'ticks'"),
    (("sq1", {"memory": "maybe"}), "memory must be true or false"),
    (("sq1", {"label": ""}), "--label must be some text"),
    (("a9", {"ticks": "2"}), "no node 'a9'"),
])
def test_bad_settings(built, args, message):
    with pytest.raises(BtufError, match=message):
        adapt.configure(built, *args)


def test_replace_swaps_the_skill_in_place(built):
    tree, _ = adapt.configure(built, "a2", {"fact": "x"})
    tree, created = adapt.replace_leaf(tree, "a2", "Wait", {"ticks": 2})
    assert created == [] and children(tree, "S1") == children(built, "S1")
    assert (tree.nodes["a2"].name, tree.nodes["a2"].params) == ("Wait", {"ticks": 2})
    tree, _ = adapt.replace_leaf(tree, "c2", "builtin:FactHolds?")
    assert (tree.nodes["c2"].plugin, tree.nodes["c2"].name) == ("builtin", "FactHolds")
    with pytest.raises(BtufError, match="swaps the skill of an action or a condition"):
        adapt.replace_leaf(built, "bc1", "Wait")
    with pytest.raises(BtufError, match="guided structure"):
        adapt.replace_leaf(built, "I0", "Wait")
    with pytest.raises(BtufError, match="not a valid skill name"):
        adapt.replace_leaf(built, "a1", "Wa it")


def test_replacing_a_chained_condition_renames_its_branch(built):
    tree, _ = adapt.replace_leaf(built, "c2", "Other")
    assert tree.nodes["bc1"].name == "Other"
    named, _ = adapt.configure(built, "bc1", {"label": "mine"})
    kept, _ = adapt.replace_leaf(named, "c2", "Other")
    assert kept.nodes["bc1"].name == "mine"  # a label given by hand stays


# --- the commands ------------------------------------------------------------------------


@pytest.fixture
def tree(tmp_path):
    path = tmp_path / "t.toml"
    for argv in (["new", path], ["add-condition", path, "FactHolds"], ["add-action", path, "Wait"],
                 ["add-action", path, "SetFact"], ["add-node", path, "sequence"]):
        assert run_btuf(*argv)[0] == 0
    return path


def files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and not p.name.endswith(".lock")}


def test_the_commands_print_no_ids_and_each_is_one_undoable_edit(tree):
    versions = [tree.read_bytes()]
    for argv in (["move", tree, "a2", "--at", "0"], ["move", tree, "a1", "--in", "sq1"],
                 ["set", tree, "a2", "ticks=0", "value=false"], ["set", tree, "sq1", "--label", "grip", "--reactive"],
                 ["replace", tree, "c1", "FactHolds", "--param", "fact=ready"], ["set", tree, "tree", "name=renamed"]):
        code, out, err = run_btuf(*argv)
        assert (code, out, err) == (0, "", ""), argv
        versions.append(tree.read_bytes())
        store.load(tree)
    edits_in_effect = history.undo_stack(history.entries(tree))
    assert len(edits_in_effect) == 4 + 6
    loaded = store.load(tree)
    assert loaded.name == "renamed" and loaded.nodes["sq1"].children == ("a1",)
    assert loaded.nodes["a2"].params == {"ticks": 0, "value": False}
    assert loaded.nodes["c1"].params == {"fact": "ready"}
    for expected in reversed(versions[:-1]):
        assert run_btuf("undo", tree)[0] == 0 and tree.read_bytes() == expected
    for expected in versions[1:]:
        assert run_btuf("redo", tree)[:2] == (0, "") and tree.read_bytes() == expected
    code, _, err = run_btuf("redo", tree)
    assert code == 2 and "nothing to redo" in err


def test_set_types_and_checks_parameters_as_param_does(tree):
    assert run_btuf("set", tree, "a1", "ticks=3")[0] == 0
    assert 'ticks = 3\n' in tree.read_text()
    assert run_btuf("set", tree, "a2", "fact='3'")[0] == 0  # quotes make a string
    assert 'fact = "3"\n' in tree.read_text()
    assert run_btuf("set", tree, "a1", "--unset", "ticks", "--unset", "result")[0] == 0  # result was never set
    assert "ticks" not in store.load(tree).nodes["a1"].params


def test_a_stale_parameter_can_always_be_unset(tree):
    text = tree.read_text().replace('[nodes.a1]\nkind = "action"\nname = "Wait"\nplugin = "builtin"\n',
                                    '[nodes.a1]\nkind = "action"\nname = "Wait"\nplugin = "builtin"\n\n'
                                    '[nodes.a1.params]\nspeed = 2\n')
    assert "speed" in text
    tree.write_text(text)
    code, _, err = run_btuf("set", tree, "a1", "ticks=2")
    assert code == 2 and "Wait has no parameter 'speed'" in err
    assert run_btuf("set", tree, "a1", "--unset", "speed")[0] == 0
    assert store.load(tree).nodes["a1"].params == {}


BAD = [
    # (argv, what the one line says) — the same table the other edits pass
    (["move", "{missing}", "a1", "--at", "0"], "no such file"),
    (["set", "{missing}", "a1", "ticks=2"], "no such file"),
    (["replace", "{missing}", "a1", "Wait"], "no such file"),
    (["redo", "{missing}"], "no such file"),
    (["move", "{t}", "a9", "--at", "0"], "no node 'a9'"),
    (["set", "{t}", "a9", "ticks=2"], "no node 'a9'"),
    (["replace", "{t}", "a9", "Wait"], "no node 'a9'"),
    (["move", "{t}", "S1", "--at", "0"], "guided structure"),
    (["move", "{t}", "I0", "--in", "sq1"], "guided structure"),
    (["set", "{t}", "R0", "ticks=1"], "settings are label, memory"),
    (["replace", "{t}", "I1", "Wait"], "guided structure"),
    (["move", "{t}", "a1", "--at", "9"], "out of range"),
    (["set", "{t}", "a1", "ticks=-1"], "must be at least 0"),
    (["set", "{t}", "a1", "result=MAYBE"], "must be one of SUCCESS, FAILURE"),
    (["replace", "{t}", "a1", "Wait", "--param", "ticks=-5"], "must be at least 0"),
    (["move", "{t}", "a1", "--at", "x"], "'x' is not a valid int"),
    (["set", "{t}", "a1", "ticks=abc"], "must be an integer"),
    (["set", "{t}", "a1", "ticks"], "expected key=value"),
    (["set", "{t}", "a1", "ticks=1", "ticks=2"], "given twice"),
    (["set", "{t}", "a1", "nope=1"], "no parameter 'nope'"),
    (["set", "{t}", "a1", "--unset", "nope"], "no parameter 'nope'"),
    (["set", "{t}", "a1", "ticks=1e999"], "must be an integer"),
    (["set", "{t}", "sq1", "--policy", "2"], "settings are label, memory, not 'policy'"),
    (["set", "{t}", "sq1", "--label", "a\x1bb"], "control character"),
    (["set", "{t}", "a1"], "nothing to set"),
    (["set", "{t}", "tree", "colour=red"], "the tree's settings are name, require-goal, not 'colour'"),
    (["set", "{t}", "tree", "name=x", "--unset", "name"], "both set and unset"),
    (["set", "{t}", "tree", "na me=x"], "expected key=value with key made of letters, digits and _ or -"),
    (["replace", "{t}", "a1", "FactHolds"], "is a condition"),
    (["replace", "{t}", "c1", "Wait"], "is a skill"),
    (["replace", "{t}", "a1", "Grasp"], "unknown skill 'Grasp'"),
    (["replace", "{t}", "sq1", "Wait"], "swaps the skill"),
    (["redo", "{t}"], "nothing to redo"),
]


@pytest.mark.parametrize("argv, says", BAD, ids=[" ".join(a[:1] + a[2:]) for a, _ in BAD])
def test_bad_input_is_one_line_exit_2_and_every_byte_kept(tree, argv, says):
    folder = tree.parent
    before = files(folder)
    code, out, err = run_btuf(*[a.format(t=tree, missing=folder / "missing.toml") for a in argv])
    assert code == 2 and out == ""
    assert err.startswith("btuf: error: ") and err.count("\n") == 1, err
    assert says in err, err
    assert files(folder) == before


def test_render_after_move_set_replace_and_redo(tree, tmp_path):
    picture = tmp_path / "t.dot"
    for argv in (["move", tree, "a2", "--at", "0"], ["set", tree, "a1", "ticks=2"], ["replace", tree, "a1", "SetFact"],
                 ["undo", tree], ["redo", tree]):
        picture.unlink(missing_ok=True)
        assert run_btuf(*argv, "--render", picture)[0] == 0
        assert "SetFact" in picture.read_text()
    before = files(tree.parent)
    code, _, err = run_btuf("move", tree, "a2", "--at", "1", "--render", tree)
    assert code == 2 and err.count("\n") == 1 and files(tree.parent) == before


# --- redo --------------------------------------------------------------------------------


def test_a_new_edit_drops_the_redo_list(tree):
    assert run_btuf("undo", tree)[0] == 0 and run_btuf("undo", tree)[0] == 0
    assert run_btuf("redo", tree)[0] == 0
    assert run_btuf("set", tree, "a1", "ticks=2")[0] == 0
    code, _, err = run_btuf("redo", tree)
    assert code == 2 and "nothing to redo" in err


def test_redo_refuses_a_hand_edited_file_unless_forced(tree):
    assert run_btuf("undo", tree)[0] == 0
    undone = tree.read_text()
    tree.write_text(undone + "# by hand\n")
    code, _, err = run_btuf("redo", tree)
    assert code == 2 and "changed outside btuf" in err and "--force" in err
    assert run_btuf("redo", tree, "--force")[0] == 0
    assert run_btuf("undo", tree)[0] == 0
    assert tree.read_text() == undone + "# by hand\n"  # undoing the redo gives back what it replaced


def test_an_undo_recorded_by_an_older_btuf_cannot_be_redone(tree):
    assert run_btuf("undo", tree)[0] == 0
    log = history.path_for(tree)
    lines = log.read_text().splitlines()
    last = json.loads(lines[-1])
    for key in ("before", "undid_command"):
        last.pop(key)
    log.write_text("\n".join(lines[:-1] + [json.dumps(last)]) + "\n")
    before = files(tree.parent)
    code, _, err = run_btuf("redo", tree)
    assert code == 2 and "recorded by an older btuf" in err and err.count("\n") == 1
    assert files(tree.parent) == before
    assert run_btuf("undo", tree)[0] == 0  # undo still walks back


def test_redo_of_a_damaged_entry_writes_nothing(tree):
    assert run_btuf("undo", tree)[0] == 0
    log = history.path_for(tree)
    lines = log.read_text().splitlines()
    last = json.loads(lines[-1])
    last["before"] = "not a tree ["
    log.write_text("\n".join(lines[:-1] + [json.dumps(last)]) + "\n")
    before = files(tree.parent)
    for force in ([], ["--force"]):
        code, _, err = run_btuf("redo", tree, *force)
        assert code == 2 and "is damaged" in err and "nothing was redone" in err
        assert files(tree.parent) == before


def test_undo_and_redo_of_a_large_tree_store_diffs(tmp_path):
    tree = edits.new_guided("big")
    for _ in range(1500):
        tree, _ = edits.add_leaf(tree, "action", "Wait")
    source, big = tmp_path / "source.toml", tmp_path / "big.toml"
    source.write_text(store.dumps(tree))
    assert len(source.read_text()) >= history.DIFF_MIN_BYTES
    assert run_btuf("new", big, "--from", source)[0] == 0
    start = big.read_bytes()
    created = history.path_for(big).stat().st_size
    assert run_btuf("move", big, "a1500", "--at", "0")[0] == 0
    moved = big.read_bytes()
    size = history.path_for(big).stat().st_size
    assert run_btuf("undo", big)[0] == 0 and big.read_bytes() == start
    assert run_btuf("redo", big)[0] == 0 and big.read_bytes() == moved
    # Undo and redo each record a diff as large as the move's own (S1's list of 1,500
    # children and the moved block), not a copy of the tree.
    assert history.path_for(big).stat().st_size - size < 2.2 * (size - created) < len(start)
    assert all("before" not in e for e in history.entries(big)[1:])
    assert run_btuf("undo", big)[0] == 0 and big.read_bytes() == start


# --- ids -----------------------------------------------------------------------------------


def test_ids_that_undo_took_away_are_not_handed_out_again(tmp_path):
    path = tmp_path / "t.toml"
    assert run_btuf("new", path)[0] == 0
    assert run_btuf("add-action", path, "Wait")[1] == "a1\n"
    assert run_btuf("chain", path, "-c", "FactHolds", "-a", "Wait")[1].split() == ["bc1", "c1", "bs1", "a2"]
    assert run_btuf("undo", path)[0] == 0 and run_btuf("undo", path)[0] == 0
    assert "[counters]" not in path.read_text() or "a = " not in path.read_text()  # back to creation
    assert run_btuf("add-action", path, "Wait")[1] == "a3\n"
    assert run_btuf("chain", path, "-c", "FactHolds", "-a", "Wait")[1].split() == ["bc2", "c2", "bs2", "a4"]
    assert run_btuf("remove", path, "a3")[0] == 0
    text = path.read_text()
    assert "a = 4\n" in text and "c = 2\n" in text  # an edit that creates nothing writes the file's own counters
    # Undo back to creation, then redo: the same nodes come back with the same ids.
    for _ in range(3):
        assert run_btuf("undo", path)[0] == 0
    assert run_btuf("redo", path)[0] == 0 and "[nodes.a3]" in path.read_text()


def test_without_its_history_a_tree_counts_from_its_own_counters(tmp_path):
    """What the README promises, exactly: never reused while the history is kept."""
    path = tmp_path / "t.toml"
    assert run_btuf("new", path)[0] == 0
    assert run_btuf("add-action", path, "Wait")[1] == "a1\n"
    assert run_btuf("undo", path)[0] == 0
    history.path_for(path).unlink()
    assert run_btuf("add-action", path, "Wait")[1] == "a1\n"


def test_spent_reads_the_counters_and_created_lists_of_edits():
    items = [{"op": "new"}, {"op": "edit", "created": ["a1", "bc2", "c3", "bs2", "a4"]},
             {"op": "edit", "created": ["a12", 7, "a", "x9", "a99999999999999999999"]}, {"op": "undo", "created": ["a50"]},
             {"op": "edit", "created": ["p1"], "counters": {"p": 1, "sq": 3, "c": 2, "bad": True, "big": 2**64}},
             {"op": "undo", "counters": {"a": 70}}]
    assert history.spent(items) == {"a": 12, "bc": 2, "c": 3, "bs": 2, "x": 9, "p": 1, "sq": 3}


# --- log lines replay exactly ----------------------------------------------------------------


def test_every_option_given_is_logged_and_no_default(tmp_path):
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        for argv in (["new", "t.toml", "--root", "sequence"], ["add-action", "t.toml", "Wait", "--at", "0"],
                     ["chain", "t.toml", "-c", "FactHolds", "-a", "Wait", "-a", "SetFact", "--at", "0"],
                     ["add-node", "t.toml", "sequence", "--reactive", "--at", "0", "--render", "x.dot"],
                     ["add-node", "t.toml", "fallback", "--memory"],
                     ["set", "t.toml", "sq1", "--memory", "--label", "0"],
                     ["set", "t.toml", "a1", "ticks=0", "result=SUCCESS"], ["undo", "t.toml"],
                     ["undo", "t.toml", "--force"], ["redo", "t.toml"]):
            assert run_btuf(*argv)[0] == 0, argv
        lines = [line.split("\t") for line in run_btuf("log", "t.toml")[1].splitlines()]
    finally:
        os.chdir(cwd)
    commands = [fields[3] for fields in lines]
    assert commands == [
        "btuf new t.toml --root sequence",
        "btuf add-action t.toml Wait --at 0",
        "btuf chain t.toml --condition FactHolds --action Wait --action SetFact --at 0",
        "btuf add-node t.toml sequence --at 0 --reactive",
        "btuf add-node t.toml fallback --memory",
        "btuf set t.toml sq1 --label 0 --memory",
        "btuf set t.toml a1 ticks=0 result=SUCCESS",
        "btuf undo t.toml",
        "btuf undo t.toml --force",
        "btuf redo t.toml",
    ]
    assert lines[7][4] == "undid 7: btuf set t.toml a1 ticks=0 result=SUCCESS"
    assert lines[8][4] == "undid 6: btuf set t.toml sq1 --label 0 --memory"
    assert lines[9][4] == "redid 9: btuf set t.toml sq1 --label 0 --memory"
    assert all(len(fields) == 4 for fields in lines[:7])


SCRIPT = """
set -e
btuf new pick.toml --name pick-and-place
btuf add-condition pick.toml 'FactHolds?' --param fact=placed
btuf add-action pick.toml SetFact --param fact=free
btuf add-action pick.toml Wait --at 0
btuf add-action pick.toml Wait --param ticks=0 --at 0
btuf chain pick.toml --at 0 --condition FactHolds --action SetFact --action Wait
btuf add-node pick.toml fallback --reactive --at 0 --label "try both"
btuf move pick.toml a1 --in fb1 --at 0
btuf set pick.toml a2 ticks=0 result=SUCCESS
btuf set pick.toml fb1 --memory --label '0'
btuf replace pick.toml a3 SetFact --param value=false
btuf undo pick.toml
btuf undo pick.toml --force
btuf redo pick.toml
btuf move pick.toml bc1 --at 3
btuf new further.toml --free --root parallel
btuf add-node further.toml retry --in R0 --count 2
btuf add-action further.toml Wait --in d1 --param ticks=5
btuf set further.toml R0 --policy 1
btuf set further.toml tree name=further
btuf attach pick.toml further.toml --name place-further --at 0
btuf move pick.toml p1 --in sq9 || true
btuf check pick.toml --simulator null --ignore no-goal@bc1 --save || true
btuf new copy.toml --from pick.toml
btuf remove copy.toml a1
btuf undo copy.toml
btuf add-action copy.toml Wait --in p1
"""


def run_script(folder, script):
    env = dict(os.environ, PATH=f"{os.path.dirname(btuf_executable())}:{os.environ['PATH']}")
    return subprocess.run(["bash", "-c", script], cwd=folder, env=env, capture_output=True, text=True)


def test_replaying_the_log_of_a_script_gives_the_same_bytes(tmp_path):
    built = tmp_path / "built"
    built.mkdir()
    proc = run_script(built, SCRIPT)
    assert proc.returncode == 0, proc.stderr
    for name in ("further.toml", "pick.toml", "copy.toml"):
        fresh = tmp_path / f"fresh-{name}"
        fresh.mkdir()
        rebuilt = replay_log(built / name, fresh, sources=built)
        assert rebuilt.read_bytes() == (built / name).read_bytes(), name


def test_eight_parallel_sets_and_moves_from_make_lose_none(tmp_path):
    path = tmp_path / "t.toml"
    assert run_btuf("new", path)[0] == 0
    for _ in range(8):
        assert run_btuf("add-action", path, "Wait")[0] == 0
    steps = [f"set t.toml a{i} ticks={i}" for i in range(1, 5)] + [f"move t.toml a{i} --in sq1" for i in range(5, 9)]
    assert run_btuf("add-node", path, "sequence")[0] == 0
    start = path.read_bytes()
    rules = "".join(f"e{i}:\n\t{btuf_executable()} {step}\n" for i, step in enumerate(steps))
    (tmp_path / "Makefile").write_text(f"all: {' '.join(f'e{i}' for i in range(8))}\n" + rules)
    proc = subprocess.run(["make", "-j8"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    tree = store.load(path)
    assert [tree.nodes[f"a{i}"].params for i in range(1, 5)] == [{"ticks": i} for i in range(1, 5)]
    assert sorted(tree.nodes["sq1"].children) == [f"a{i}" for i in range(5, 9)]
    entries = history.entries(path)
    assert sum(1 for e in entries if e["command"].split()[1] in ("set", "move")) == 8
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    for _ in range(8):
        assert run_btuf("undo", path)[0] == 0
    assert path.read_bytes() == start


# --- random adaptations, undone, redone and replayed (the full count in make acceptance) -------

ADAPTING = ("move", "set", "replace", "undo", "redo")


def _argv(rng, tree, last=None) -> list[str]:
    """One random edit of the tree as it is, mostly sensible, sometimes not; after an undo
    or redo often another, so that redos run in a row too."""
    nodes = sorted(tree.nodes)
    leaves = [n for n in nodes if tree.nodes[n].is_leaf]
    controls = [n for n in nodes if not tree.nodes[n].is_leaf]
    op = rng.choice(ADAPTING * 3 + ("add-action", "add-condition", "chain", "add-node", "remove"))
    if last in ("undo", "redo") and rng.random() < 0.5:
        op = rng.choice(("undo", "redo"))
    if op == "add-action":
        return ["add-action", "t.toml", rng.choice(["Wait", "SetFact"]), *rng.choice([[], ["--at", "0"]])]
    if op == "add-condition":
        return ["add-condition", "t.toml", "FactHolds", "--param", f"fact=f{rng.randint(0, 2)}"]
    if op == "chain":
        return ["chain", "t.toml", "-c", "FactHolds", "-a", rng.choice(["Wait", "SetFact"]), "--at", str(rng.randint(0, 2))]
    if op == "add-node":
        kind = rng.choice(["sequence", "fallback", "parallel", "retry"])
        return ["add-node", "t.toml", kind, *(["--count", "2"] if kind == "retry" else [])]
    if op == "remove":
        return ["remove", "t.toml", rng.choice(nodes)]
    if op in ("undo", "redo"):
        return [op, "t.toml"]
    if op == "move":
        where = rng.choice([["--at", str(rng.randint(0, 3))], ["--in", rng.choice(controls)],
                            ["--in", rng.choice(controls), "--at", "0"]])
        return ["move", "t.toml", rng.choice(nodes), *where]
    node = tree.nodes[rng.choice(leaves if rng.random() < 0.7 else controls)]
    if op == "replace":
        skill = "FactHolds" if node.kind == "condition" else rng.choice(["Wait", "SetFact"])
        return ["replace", "t.toml", node.id, skill, *rng.choice([[], ["--param", "ticks=0" if skill != "FactHolds" else "fact=g"]])]
    if node.is_leaf:
        choices = {"Wait": ["ticks=2", "ticks=0", "result=FAILURE", "--unset=ticks"],
                   "SetFact": ["fact=g", "value=false", "ticks=0", "--unset=value"],
                   "FactHolds": ["fact=g", "fact=f1", "--unset=fact"]}.get(node.name, ["ticks=1"])
    else:
        choices = {"sequence": ["--reactive", "--memory", "--label=L", "--unset=memory"],
                   "fallback": ["--memory", "--label=0", "--unset=label"],
                   "parallel": ["--policy=one", "--policy=1", "--unset=policy"],
                   "decorator": ["--count=3", "count=1", "--label=again"]}[node.kind]
    picked = rng.sample(choices, min(len(choices), rng.randint(1, 2)))
    return ["set", "t.toml", node.id, *[w for p in picked for w in (p.split("=", 1) if p.startswith("--") else [p])]]


def random_adaptations(tmp_path, monkeypatch, seeds) -> set:
    """One seeded script of adapting commands per seed: every tree stays valid, undo and
    redo are byte-exact, and the log replays to the same bytes. Returns the pairs of
    consecutive successful adapting commands seen, e.g. ("move", "redo")."""
    import random

    # What is checked here is what the edits do, not what a power cut leaves (the crash
    # and fault-injection tests do that): syncing 4,000 files to disk would be most of its time.
    monkeypatch.setattr(os, "fsync", lambda fd: None)

    pairs = set()
    cwd = os.getcwd()
    try:
        for seed in seeds:
            rng = random.Random(seed)
            folder = tmp_path / f"s{seed}"
            folder.mkdir()
            os.chdir(folder)
            path = folder / "t.toml"
            assert run_btuf("new", "t.toml")[0] == 0
            undo_stack, redo_stack, last = [], [], None  # the texts undo and redo must give back
            for argv in (["add-condition", "t.toml", "FactHolds"], ["add-action", "t.toml", "Wait"],
                         ["chain", "t.toml", "-c", "FactHolds", "-a", "SetFact"], ["add-node", "t.toml", "sequence"]):
                undo_stack.append(path.read_text())
                assert run_btuf(*argv)[0] == 0
            for _ in range(7):
                argv = _argv(rng, store.load(path), last)
                before = files(folder)
                text = path.read_text()
                code, out, err = run_btuf(*argv)
                assert code in (0, 2) and "Traceback" not in err, (seed, argv, err)
                op = argv[0]
                if code == 2:
                    assert files(folder) == before and err.count("\n") == 1, (seed, argv, err)
                    assert not (op == "undo" and undo_stack) and not (op == "redo" and redo_stack), (seed, err)
                    last = None
                    continue
                if op == "undo":
                    assert path.read_text() == undo_stack.pop(), (seed, "undo is not byte-exact")
                    redo_stack.append(text)
                elif op == "redo":
                    assert path.read_text() == redo_stack.pop(), (seed, "redo is not byte-exact")
                    undo_stack.append(text)
                else:
                    undo_stack.append(text)
                    redo_stack.clear()
                if op in ("move", "set", "replace"):
                    assert out == "", argv
                store.load(path)  # valid
                if last in ADAPTING and op in ADAPTING:
                    pairs.add((last, op))
                last = op
            os.chdir(cwd)
            fresh = tmp_path / f"r{seed}"
            fresh.mkdir()
            assert replay_log(path, fresh).read_bytes() == path.read_bytes(), seed
    finally:
        os.chdir(cwd)
    return pairs


def test_random_adaptations_stay_valid_exact_and_replayable(tmp_path, monkeypatch):
    """50 seeded scripts: what each one checks, in seconds."""
    random_adaptations(tmp_path, monkeypatch, range(50))


@pytest.mark.acceptance
def test_200_random_adaptations_stay_valid_exact_and_replayable(tmp_path, monkeypatch):
    """The full count, which meets every pair of adapting commands (129 seeds do, today)."""
    pairs = random_adaptations(tmp_path, monkeypatch, range(200))
    # Every combination, but an edit followed by a redo: the edit dropped what could be redone.
    every = {(a, b) for a in ADAPTING for b in ADAPTING if not (a in ("move", "set", "replace") and b == "redo")}
    assert pairs == every, sorted(every - pairs)


# --- the run suggests these commands; names are found by what people type ------------------


def _failed_run(tree, registry):
    from btuf_cli.running import compile as compiler
    from btuf_cli.running import engine, suggest
    from btuf_cli.plugins.builtin_behaviours import NullWorld

    world = NullWorld()
    world.reset(None, 0)
    compiled = compiler.build(compiler.plan(tree, registry, "null"), world)

    def on_failure(failure, _):
        suggest.evaluate_facts(compiled, registry, "null", world, failure)

    result = engine.run(compiled, world, max_ticks=100, on_failure=on_failure)
    return result.failure


@pytest.fixture
def fake_registry():
    from btuf_cli.plugins.registry import load_registry
    from test_engine import with_fake_skills

    return with_fake_skills(load_registry(True))


def test_a_misordered_action_is_moved_not_copied(fake_registry):
    from btuf_cli.running import suggest

    tree = edits.new_guided("t")
    tree, _ = edits.add_leaf(tree, "condition", "Reached")
    for name, params in (("SetFact", {"fact": "Blocked", "ticks": 0}), ("Reach", {}), ("FreeArm", {}),
                         ("RemoveObstacle", {})):
        tree, _ = edits.add_leaf(tree, "action", name, params)
    failure = _failed_run(tree, fake_registry)
    assert failure.node == "a2"
    advice = suggest.suggest(tree, "t.toml", fake_registry, "null", failure)
    commands = [c for c, _ in advice]
    assert commands[:2] == ["btuf move t.toml a3 --at 1", "btuf move t.toml a4 --at 1"]
    assert not any(c.startswith("btuf add-action") for c in commands)  # no second copy
    assert "runs after Reach: move it before" in advice[0][1]
    # Following the advice makes the run succeed.
    fixed, _ = adapt.move(tree, "a3", at=1)
    fixed, _ = adapt.move(fixed, "a4", at=1)
    assert _failed_run(fixed, fake_registry) is None


def test_a_misordered_chained_branch_moves_whole_and_an_action_elsewhere_stays(fake_registry):
    from btuf_cli.running import suggest

    tree = edits.new_guided("t")
    tree, _ = edits.add_leaf(tree, "action", "SetFact", {"fact": "Blocked", "ticks": 0})  # a1
    tree, _ = edits.add_leaf(tree, "action", "Reach")  # a2
    tree, _ = edits.chain(tree, "Blocked", [("FreeArm", {})])  # bc1 c1 bs1 a3: after the reach
    failure = _failed_run(tree, fake_registry)
    assert failure.node == "a2" and failure.facts["Blocked"] is True
    commands = [c for c, _ in suggest.suggest(tree, "t.toml", fake_registry, "null", failure)]
    assert commands[0] == "btuf move t.toml bc1 --at 1"
    # The reach inside a branch of its own, FreeArm in the outer list after it: not moved
    # into the branch (the outer list may need it there), the other forms instead.
    nested = edits.new_guided("t")
    nested, _ = edits.add_leaf(nested, "action", "SetFact", {"fact": "Blocked", "ticks": 0})  # a1
    nested, _ = edits.add_node(nested, "sequence")  # sq1
    nested, _ = edits.add_leaf(nested, "action", "Reach", into="sq1")  # a2
    nested, _ = edits.add_leaf(nested, "action", "FreeArm")  # a3
    failure = _failed_run(nested, fake_registry)
    commands = [c for c, _ in suggest.suggest(nested, "t.toml", fake_registry, "null", failure)]
    assert not any(c.startswith("btuf move") for c in commands)
    assert "btuf add-action t.toml FreeArm --in sq1 --at 0" in commands


def test_a_parameter_off_its_default_is_set_back_and_run_options_are_kept(tmp_path):
    path = tmp_path / "t.toml"
    for argv in (["new", path], ["add-action", path, "Wait", "--param", "result=FAILURE", "--param", "ticks=1"]):
        assert run_btuf(*argv)[0] == 0
    code, out, err = run_btuf("run", path, "--simulator", "null", "--seed", "4", "--json")
    data = json.loads(out)
    assert code == 1 and data["suggestions"] == [f"btuf set {path} a1 --unset result"]
    assert "not its default 'SUCCESS'" in data["hints"][0]
    assert run_btuf(data["suggestions"][0].split()[1], *data["suggestions"][0].split()[2:])[0] == 0
    assert run_btuf("run", path, "--simulator", "null")[0] == 0
    # A skill that raised: see its traceback in the same world, with the same seed.
    assert run_btuf("replace", path, "a1", "Raise")[0] == 0
    code, out, _ = run_btuf("run", path, "--simulator", "null", "--seed", "4", "--max-ticks", "50", "--json")
    assert json.loads(out)["suggestions"] == [f"btuf --debug run {path} --simulator null --max-ticks 50 --seed 4"]
    assert run_btuf("replace", path, "a1", "Wait", "--param", "ticks=90")[0] == 0
    code, out, _ = run_btuf("run", path, "--simulator", "null", "--max-ticks", "5", "--json")
    assert json.loads(out)["suggestions"] == [f"btuf run {path} --simulator null --seed 0 --max-ticks N"]


def test_episodes_suggest_the_seed_that_failed(tmp_path):
    path = tmp_path / "t.toml"
    for argv in (["new", path], ["add-action", path, "Raise"]):
        assert run_btuf(*argv)[0] == 0
    code, out, _ = run_btuf("run", path, "--simulator", "null", "--seed", "7", "--episodes", "2", "--json")
    assert json.loads(out)["suggestions"] == [f"btuf --debug run {path} --simulator null --seed 7"]


def test_names_are_found_by_prefix_and_part():
    from btuf_cli.document.names import closest

    names = ["GraspObjectWithGripper", "ReachObjectWithArm", "PlaceObjectOnTable", "PlaceObjectFurtherAwayOnTable",
             "SetFact", "Wait"]
    assert closest("Grasp", names) == ["GraspObjectWithGripper"]
    assert closest("Reach", names) == ["ReachObjectWithArm"]  # not SetFact, a few letters away
    assert closest("place", names) == ["PlaceObjectOnTable", "PlaceObjectFurtherAwayOnTable"]
    assert closest("WithArm", names) == ["ReachObjectWithArm"]
    assert closest("Wiat", names) == ["Wait"] and closest("wait", names) == ["Wait"]
    assert closest("Ob", names) == []  # two letters are part of too much
    assert closest("Zebra", names) == []


def test_unknown_names_and_targets_suggest_what_was_meant(tree):
    code, _, err = run_btuf("add-action", tree, "Set")
    assert code == 2 and "did you mean SetFact?" in err
    code, _, err = run_btuf("set", tree, "Fact", "ticks=1")
    assert code == 2 and "did you mean c1 (FactHolds), a2 (SetFact)?" in err


def test_pybullet_names_by_prefix(tmp_path):
    pytest.importorskip("btuf_pybullet")
    path = tmp_path / "t.toml"
    assert run_btuf("new", path)[0] == 0
    for typed, meant in (("Grasp", "GraspObjectWithGripper"), ("Reach", "ReachObjectWithArm"),
                         ("Obstacle", "RemoveObstacleWithGripper")):
        code, _, err = run_btuf("add-action", path, typed)
        assert code == 2 and err == f"btuf: error: unknown skill {typed!r}; did you mean {meant}?\n"
    code, _, err = run_btuf("add-condition", path, "Grasped")
    assert code == 2 and "did you mean ObjectGraspedWithGripper?" in err


def test_ids_of_an_undone_attach_are_not_reused(tmp_path):
    """attach prints only its branch's id, but its copies' ids are spent too."""
    tree, other = tmp_path / "t.toml", tmp_path / "o.toml"
    for argv in (["new", tree], ["new", other], ["add-action", other, "Wait"]):
        assert run_btuf(*argv)[0] == 0
    assert run_btuf("attach", tree, other)[1] == "p1\n"
    copied = set(store.load(tree).nodes) - {"R0", "S0", "F0", "S1", "I1", "I0"}
    assert run_btuf("undo", tree)[0] == 0
    assert run_btuf("add-action", tree, "Wait")[1] not in {f"{i}\n" for i in copied}
    assert run_btuf("attach", tree, other)[1] == "p2\n"
    assert not copied & set(store.load(tree).nodes)


def test_an_imported_placeholder_is_replaced_by_a_real_skill(built):
    import dataclasses

    from btuf_cli.document.model import Node

    holder = Node("a9", "action", "MoveBase", params={"goal": "kitchen"}, role="placeholder", label="MoveBase")
    tree = built.with_nodes({"a9": holder, "S1": dataclasses.replace(built.nodes["S1"],
                                                                    children=built.nodes["S1"].children + ("a9",))})
    with pytest.raises(BtufError, match="placeholder for BehaviorTree.CPP's MoveBase; replace it"):
        adapt.configure(tree, "a9", {"goal": "hall"})
    done, _ = adapt.replace_leaf(tree, "a9", "Wait", {"ticks": 1})
    assert done.nodes["a9"] == Node("a9", "action", "Wait", params={"ticks": 1})
    validate(done)


def test_into_a_guided_root_means_its_lists(built):
    tree, _ = adapt.move(built, "sq1", into="R0", at=0)
    assert children(tree, "S1")[0] == "sq1"
    tree, _ = adapt.move(built, "c2", into="R0")
    assert children(tree, "F0") == ["c1", "c2", "S1"]


def test_replace_with_another_plugins_skill_keeps_the_parameters_it_declares(tmp_path, monkeypatch):
    """`replace TREE a1 plugin:Name`: the old leaf's parameters that the new skill declares
    stay (and fit its types); those it does not declare go; `--param` still wins."""
    from btuf_testing import make_dist

    site = tmp_path / "site"
    site.mkdir()
    make_dist(site, "btuf_waiter", '''
        from btuf_cli.api import Param, Skill, hookimpl

        @hookimpl
        def btuf_register_skills(register):
            register(Skill("Wait", "Another wait.", "btuf_waiter:nothing", simulators=("null",),
                           params=(Param("ticks", int, 1, "ticks"), Param("note", str, "", "a note"))))
    ''', "waiter")
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.chdir(tmp_path)
    assert run_btuf("new", "t.toml")[0] == 0
    assert run_btuf("add-action", "t.toml", "Wait", "--param", "ticks=3", "--param", "result=FAILURE")[0] == 0
    code, _, err = run_btuf("replace", "t.toml", "a1", "waiter:Wait", "--param", "note=hi")
    assert code == 0, err
    leaf = store.load(tmp_path / "t.toml").nodes["a1"]
    assert (leaf.plugin, leaf.params) == ("waiter", {"ticks": 3, "note": "hi"})
    code, _, err = run_btuf("replace", "t.toml", "a1", "builtin:Wait", "--param", "ticks=5")
    assert code == 0, err
    assert store.load(tmp_path / "t.toml").nodes["a1"].params == {"ticks": 5}
