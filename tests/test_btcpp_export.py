"""`btuf export`: BehaviorTree.CPP 4 XML that BT.CPP itself loads and runs as btuf does,
and that imports back to the very same tree."""

from __future__ import annotations

import random
import xml.etree.ElementTree as ET

import pytest
from typer.testing import CliRunner

from btcpp_replay import Script, btcpp_replay, btuf_replay
from btuf_cli.document import edits, store
from btuf_cli.cli import app
from btuf_cli.interchange import btcpp_check, btcpp_import, btcpp_xml
from btuf_cli.document.model import Node
from btuf_cli.plugins.registry import registry_cached
from btuf_testing import PICK_INSPECT_PLACE

bt = pytest.importorskip("behaviortreepy")
runner = CliRunner()


def btuf(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def registry():
    return registry_cached()


# --- trees of every shape -----------------------------------------------------------


def pick_inspect_place():
    """The phase-3 tree of the thesis's experiment, as trees/Makefile builds it."""
    tree = edits.new_guided("pick-inspect-place")
    tree, _ = edits.add_leaf(tree, "condition", "ObjectPlacedOnTable")
    for skill in PICK_INSPECT_PLACE:
        tree, _ = edits.add_leaf(tree, "action", skill)
    tree, _ = edits.chain(tree, "ObstacleRemoved", [("RemoveObstacleWithGripper", {})], at=1)
    return tree


def with_alternative():
    """Chained branches inside chained branches, and an attached tree (a SubTree)."""
    tree = pick_inspect_place()
    tree, _ = edits.chain(tree, "ObjectGraspedWithGripper", [("GraspObjectWithGripper", {})], replace_target="a3")
    tree, _ = edits.chain(tree, "ObjectReachedWithArm", [("ReachObjectWithArm", {})], into="bs2", at=0)
    other = edits.new_guided("place-further")
    other, _ = edits.add_leaf(other, "action", "PlaceObjectFurtherAwayOnTable")
    tree, _ = edits.attach(tree, other, "place-further", "place-further.toml")
    return tree


def decorated():
    """Decorators with a BT.CPP counterpart of the same semantics, and both kinds of memory."""
    tree = edits.new_free("decorated", "fallback")
    for kind, options in (("inverter", {}), ("success-is-failure", {}), ("failure-is-success", {}),
                          ("success-is-running", {})):
        tree, (deco,) = edits.add_node(tree, kind, into="R0", params=options)
        tree, (seq,) = edits.add_node(tree, "sequence", into=deco, memory=kind != "inverter")
        tree, _ = edits.add_leaf(tree, "condition", "FactHolds", into=seq)
        tree, _ = edits.add_leaf(tree, "action", "Wait", into=seq)
    tree, (fb,) = edits.add_node(tree, "fallback", into="R0", memory=True, label="last resort")
    tree, _ = edits.add_leaf(tree, "action", "SetFact", into=fb)
    tree, _ = edits.add_leaf(tree, "action", "Wait", into=fb)
    return tree


def every_field():
    """Every field btuf stores: labels, params of each type, plugin prefixes, policies, options."""
    tree = edits.new_free("every field", "sequence", memory=False)
    tree, _ = edits.add_leaf(tree, "action", "builtin:Wait", {"ticks": 3, "result": "FAILURE"}, into="R0")
    tree, _ = edits.add_leaf(tree, "action", "SetFact", {"fact": "a&b <c> \"d\"", "value": False}, into="R0")
    tree, _ = edits.add_leaf(tree, "action", "Wait", {"result": "3"}, into="R0")  # a string that reads as a number
    for policy in ("all", "one", 2, 5):
        tree, (pl,) = edits.add_node(tree, "parallel", into="R0", policy=policy)
        for _ in range(3):
            tree, _ = edits.add_leaf(tree, "condition", "FactHolds", into=pl)
    for kind, options in (("repeat", {"count": 3}), ("retry", {"count": 2}), ("timeout", {"duration": 2.5}),
                          ("timeout", {"duration": 1 / 30}), ("one-shot", {}), ("failure-is-running", {}),
                          ("running-is-success", {}), ("running-is-failure", {})):
        tree, (deco,) = edits.add_node(tree, kind, into="R0", params=options, label=f"my {kind}")
        tree, _ = edits.add_leaf(tree, "action", "Wait", into=deco)
    tree, _ = edits.add_node(tree, "sequence", into="R0", label="empty")
    tree, _ = edits.add_node(tree, "fallback", into="R0")
    tree, _ = edits.add_node(tree, "parallel", into="R0", policy=2)
    return tree


TREES = {"guided": lambda: edits.new_guided("new"), "pick_inspect_place": pick_inspect_place,
         "with_alternative": with_alternative, "decorated": decorated, "every_field": every_field}


def exported(tree, registry) -> str:
    return btcpp_xml.to_text(btcpp_xml.export(tree, registry))


def reimported(text: str, tmp_path, registry, name: str):
    path = tmp_path / "tree.xml"
    path.write_text(text)
    return btcpp_import.convert(btcpp_import.load(path), registry, name=name, allow_unknown=True).tree


# --- TOML → XML → TOML --------------------------------------------------------------


@pytest.mark.parametrize("make", TREES.values(), ids=TREES.keys())
def test_an_export_imports_back_to_the_same_tree_byte_for_byte(make, tmp_path, registry):
    tree = make()
    back = reimported(exported(tree, registry), tmp_path, registry, tree.name)
    assert store.dumps(back) == store.dumps(tree)  # nodes, kinds, params and their types, memory, policies,
    # roles, labels, ids, counters, structure and order


def test_the_same_tree_gives_the_same_bytes(registry):
    assert exported(with_alternative(), registry) == exported(with_alternative(), registry)


def test_without_the_plugin_the_tree_still_round_trips(tmp_path):
    tree = every_field()
    back = reimported(exported(tree, None), tmp_path, None, tree.name)
    assert store.dumps(back) == store.dumps(tree)


# --- what the XML says ---------------------------------------------------------------


def test_the_mapping_follows_the_semantics(registry):
    root = ET.fromstring(exported(with_alternative(), registry))
    assert root.get("BTCPP_format") == "4" and root.get("main_tree_to_execute") == "pick-inspect-place"
    trees = {t.get("ID"): t for t in root.findall("BehaviorTree")}
    assert list(trees) == ["pick-inspect-place", "place-further"]
    top = trees["pick-inspect-place"][0]
    assert (top.tag, top.get("_btuf_id")) == ("Fallback", "R0")  # the root keeps its memory
    goal = top.find("Sequence/ReactiveFallback")  # the goal re-checks its conditions every tick
    assert goal.get("_btuf_id") == "F0" and goal[0].tag == "ObjectPlacedOnTable"
    actions = goal.find("Sequence")  # actions resume where they were
    assert [c.tag for c in actions][:4] == ["FreeArmFromUnderneathTable", "ReactiveFallback", "ReachObjectWithArm",
                                          "ReactiveFallback"]
    call, reset = top[1], top[2]
    assert (call.tag, call.get("ID")) == ("SubTree", "place-further")
    assert trees["place-further"][0].get("_btuf_role") == "attached"
    assert reset.tag == "ForceFailure" and reset[0].get("_btuf_role") == "reset"  # the reset reads as failure


def test_the_models_declare_every_leaf_with_its_ports(registry):
    root = ET.fromstring(exported(every_field(), registry))
    models = {m.get("ID"): m for m in root.find("TreeNodesModel")}
    leaves = {e.tag for e in root.iter() if e.get("_btuf_id") and not len(e) and e.tag not in
              ("AlwaysSuccess", "AlwaysFailure")}
    assert leaves <= set(models)
    assert models["FactHolds"].tag == "Condition" and models["Wait"].tag == "Action"
    ports = {p.get("name"): p for p in models["Wait"].findall("input_port")}
    assert (ports["ticks"].get("type"), ports["ticks"].get("default")) == ("int", "1")
    assert ports["ticks"].text == "ticks to stay RUNNING"
    assert {"FailureIsRunning", "RunningIsSuccess", "RunningIsFailure"} <= set(models)  # custom decorators
    assert models["FailureIsRunning"].tag == "Decorator"
    assert "Sequence" not in models and "Inverter" not in models  # Groot2 knows its built-ins


def test_empty_control_nodes_become_the_constant_they_are_in_btuf(registry):
    root = ET.fromstring(exported(every_field(), registry))
    empty = {e.get("_btuf_id"): e.tag for e in root.iter() if e.get("_btuf_kind")}
    assert empty == {"sq1": "AlwaysSuccess", "fb1": "AlwaysFailure", "pl5": "AlwaysFailure"}
    new = ET.fromstring(exported(edits.new_guided("new"), registry))
    assert [e.tag for e in new.iter() if e.get("_btuf_id") == "S1"] == ["AlwaysFailure"]  # no actions: fails


def test_notes_say_what_bt_cpp_does_differently(registry):
    notes = btcpp_xml.export(every_field(), registry).notes
    text = "\n".join(notes)
    for needle in ("timeout d3: BT.CPP's Timeout counts wall-clock milliseconds", "repeat d1", "retry d2",
                   "one-shot d5", "parallel pl1", "custom decorator FailureIsRunning"):
        assert needle in text
    assert btcpp_xml.export(pick_inspect_place(), registry).notes == []  # the demo trees lose nothing


def test_a_decorator_without_a_child_cannot_be_exported():
    tree = edits.new_free("t")
    tree, _ = edits.add_node(tree, "inverter", into="R0")
    with pytest.raises(Exception, match="decorator d1 .* has no child"):
        btcpp_xml.export(tree)


def test_names_bt_cpp_refuses_are_made_valid_ids(registry):
    tree = edits.new_guided("my tree: v1.0")
    tree, _ = edits.add_leaf(tree, "action", "Wait")
    root = ET.fromstring(exported(tree, registry))
    assert root.get("main_tree_to_execute") == "my_tree__v1_0"
    named = edits.new_guided("Wait")  # a tree named like a node it uses
    named, _ = edits.add_leaf(named, "action", "Wait")
    assert ET.fromstring(exported(named, registry)).get("main_tree_to_execute") == "Wait_2"


# --- BT.CPP itself -------------------------------------------------------------------


@pytest.mark.parametrize("make", TREES.values(), ids=TREES.keys())
def test_bt_cpp_loads_every_export(make, registry):
    text = exported(make(), registry)
    declared = btcpp_check.models(text)
    loaded = btcpp_check.factory(declared).create_tree_from_text(btcpp_check.loadable(text, declared))
    assert loaded.root_node().name() in ("root", "sequence", "every field", "fallback")
    btcpp_check.check(text)


def test_bt_cpp_refuses_a_leaf_its_model_does_not_declare(registry):
    text = exported(pick_inspect_place(), registry).replace('<Action ID="GraspObjectWithGripper">', '<Action ID="X">')
    with pytest.raises(Exception, match="Node not recognized: GraspObjectWithGripper"):
        btcpp_check.check(text)


def test_bt_cpp_checks_the_built_in_ports(registry):
    """Ports of BT.CPP's own nodes are checked and converted by BT.CPP: a wrong one is refused."""
    text = exported(every_field(), registry)
    btcpp_check.check(text)
    with pytest.raises(Exception, match="timeout_ms"):
        btcpp_check.check(text.replace('msec="2500"', 'timeout_ms="2500"'))
    with pytest.raises(Exception, match="num_attempts"):
        btcpp_check.check(text.replace('num_attempts="2"', 'num_attempts="two"'))


def _random_script(seed: int):
    """Statuses a leaf returns: conditions succeed or fail, actions also run, at random per tick."""
    rng = random.Random(seed)
    cache: dict = {}

    def status(tree, node_id: str, tick: int) -> str:
        key = (node_id, tick)
        if key not in cache:
            kind = tree.nodes[node_id].kind
            choices = ["SUCCESS", "FAILURE"] if kind == "condition" else ["RUNNING", "RUNNING", "SUCCESS", "FAILURE"]
            cache[key] = rng.choice(choices)
        return cache[key]

    return status


SEMANTIC = {"pick_inspect_place": pick_inspect_place, "with_alternative": with_alternative, "decorated": decorated}


@pytest.mark.parametrize("make", SEMANTIC.values(), ids=SEMANTIC.keys())
@pytest.mark.parametrize("seed", range(12))
def test_bt_cpp_ticks_the_export_as_btuf_ticks_the_tree(make, seed, registry):
    """The semantic round trip: statuses of a btuf run, replayed in BT.CPP, give the same
    leaf ticks in the same order and the same root result."""
    tree = make()
    status = _random_script(seed)
    original = btuf_replay(tree, lambda node, tick: status(tree, node, tick), max_ticks=60)
    script = Script(original.trace).status
    again = btuf_replay(tree, script, max_ticks=60)
    assert again.trace == original.trace and again.leaf_ticks == original.leaf_ticks  # the replay is faithful
    theirs = btcpp_replay(tree, script, max_ticks=60, registry=registry)
    assert theirs.leaf_ticks == original.leaf_ticks
    assert theirs.result == original.result


@pytest.mark.parametrize("kind, result", [("retry", "FAILURE"), ("repeat", "SUCCESS")])
def test_the_documented_difference_of_retry_and_repeat_shows_in_bt_cpp(kind, result, registry):
    """BT.CPP's RetryUntilSuccessful and Repeat return RUNNING after each attempt and wake the
    tree: ``tickOnce()`` ticks it again at once, so every attempt falls in one call, while
    ``tickExactlyOnce()`` makes one a tick, as btuf does (README: the mapping table)."""
    tree = edits.new_free(kind)
    tree, _ = edits.add_node(tree, kind, into="R0", params={"count": 3})
    tree, _ = edits.add_leaf(tree, "condition", "FactHolds", into="d1")
    answer = (lambda node, tick: "FAILURE" if kind == "retry" else "SUCCESS")
    ours = btuf_replay(tree, answer, max_ticks=10)
    exactly = btcpp_replay(tree, answer, max_ticks=10, registry=registry)
    at_once = btcpp_replay(tree, answer, max_ticks=10, registry=registry, tick="once")
    assert ours.result == exactly.result == at_once.result == result
    assert ours.leaf_ticks == exactly.leaf_ticks == [(1, "c1"), (2, "c1"), (3, "c1")]
    assert at_once.leaf_ticks == [(1, "c1"), (1, "c1"), (1, "c1")]


# --- the command ----------------------------------------------------------------------


def test_export_command_writes_the_file_or_stdout(tmp_path):
    tree = tmp_path / "t.toml"
    assert btuf("new", tree).exit_code == 0
    assert btuf("add-action", tree, "Wait").exit_code == 0
    result = btuf("export", tree, "-o", tmp_path / "t.xml")
    assert result.exit_code == 0 and result.stdout == ""
    text = (tmp_path / "t.xml").read_text()
    assert text.startswith('<?xml version="1.0" encoding="UTF-8"?>\n<root BTCPP_format="4"')
    stdout = btuf("export", tree)
    assert stdout.exit_code == 0 and stdout.stdout == text
    assert btuf("export", tree, "-o", "-", "--check").exit_code == 0


@pytest.mark.parametrize("args, needle", [
    (("-o", "t.json"), "must end in .xml"),
    (("-o", "t.btlog"), "needs --trace"),
    (("-o", "folder.xml"), "is a folder"),
    (("--trace", "none.jsonl", "-o", "t.btlog"), "no such trace file"),
    (("--trace", "t.toml", "-o", "t.xml"), "must end in .btlog"),
])
def test_export_bad_input_is_one_line_and_exit_2(tmp_path, monkeypatch, args, needle):
    monkeypatch.chdir(tmp_path)
    assert btuf("new", "t.toml").exit_code == 0
    (tmp_path / "folder.xml").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    result = btuf("export", "t.toml", *args)
    assert result.exit_code == 2 and needle in result.stderr and result.stderr.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_export_check_exit_1_when_bt_cpp_refuses(tmp_path, monkeypatch):
    """A placeholder of a node BT.CPP does not know (a custom control) cannot load there."""
    tree = edits.new_free("t")
    holder = Node("sq1", "sequence", "MyControl", ("a1", "a2"), role="placeholder", label="MyControl")
    tree = tree.with_nodes({"sq1": holder, "a1": Node("a1", "action", "Wait"), "a2": Node("a2", "action", "Wait"),
                            "R0": Node("R0", "sequence", "sequence", ("sq1",), memory=True)})
    store.write_atomic(tmp_path / "t.toml", store.dumps(tree))
    result = btuf("export", tmp_path / "t.toml", "-o", tmp_path / "t.xml", "--check")
    assert result.exit_code == 1 and "BehaviorTree.CPP refuses it: " in result.stderr
    assert "Node not recognized: MyControl" in result.stderr
