"""`btuf import`: BehaviorTree.CPP 3 and 4 files (the examples of ../shared/btcpp/xml) as btuf trees,
with their history started, their losses reported, and bad input refused without a trace."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from btuf_cli.document import store
from btuf_cli.cli import app
from btuf_cli.interchange import btcpp_check, btcpp_import, btcpp_xml
from btuf_cli.plugins.registry import registry_cached

runner = CliRunner()
SHARED = Path(__file__).resolve().parent / "btcpp_xml"  # BT.CPP's own example trees (see its README)
EXAMPLES = sorted(SHARED.rglob("*.xml"))


def btuf(*args):
    return runner.invoke(app, [str(a) for a in args])


def write(tmp_path, text: str, name: str = "t.xml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def convert(path, allow_unknown=True, **options):
    return btcpp_import.convert(btcpp_import.load(path), registry_cached(), allow_unknown=allow_unknown, **options)


# --- the BT.CPP examples -----------------------------------------------------------------


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_every_example_imports_and_exports_to_xml_bt_cpp_loads(path, tmp_path):
    pytest.importorskip("behaviortreepy")
    tree_path = tmp_path / "t.toml"
    result = btuf("import", path, "-o", tree_path, "--allow-unknown")
    assert result.exit_code == 0, result.stderr
    text = btcpp_xml.to_text(btcpp_xml.export(store.load(tree_path), registry_cached()))
    if path.name.startswith("14_"):  # the example itself is invalid: BT.CPP refuses it, and so its export
        with pytest.raises(Exception, match=r"\[timeout_ms\]"):
            btcpp_check.check(text)
        return
    btcpp_check.check(text)


def test_unknown_parts_are_one_error_that_lists_them_all(tmp_path):
    out = tmp_path / "t.toml"
    result = btuf("import", SHARED / "03_t11_groot_howto_autoremap.xml", "-o", out)
    assert result.exit_code == 2 and result.stderr.count("\n") == 1
    message = result.stderr
    for needle in ("node types: Script (line 5)", "skills: UpdatePosition (line 6), IsDoorClosed (line 9)",
                   "pre/post-condition scripts (left out): _onSuccess (line 18)", "--allow-unknown"):
        assert needle in message
    assert not out.exists() and not (tmp_path / ".t.toml.history").exists()


def test_losses_are_reported_not_silent(tmp_path):
    result = btuf("import", SHARED / "11_blackboard_repeat_subtree_autoremap.xml", "-o", tmp_path / "t.toml",
                  "--allow-unknown")
    assert result.exit_code == 0
    warnings = result.stderr
    assert "SubTree UpdPosPlus" in warnings and "_autoremap, new_pos left out (btuf has no blackboard" in warnings
    assert "Repeat (" in warnings and "tickOnce()" in warnings
    assert "imported as placeholders that `btuf run` reports - node types: SetBlackboard" in warnings


def test_a_subtree_is_inlined_and_the_mapping_keeps_semantics():
    tree = convert(SHARED / "01_t05_crossdoor.xml").tree
    kinds = [(n.id, n.kind, n.name, n.memory) for n, _ in tree.walk()]
    assert kinds[:4] == [("R0", "sequence", "sequence", True), ("fb1", "fallback", "fallback", True),
                         ("d1", "decorator", "inverter", None), ("a1", "action", "IsDoorClosed", None)]
    # (a compact tag that no model, explicit tag or installed plugin calls a condition is an action)
    door = tree.nodes["fb2"]  # the DoorClosed subtree, inlined where it is called
    assert [tree.nodes[c].name for c in door.children] == ["OpenDoor", "retry", "SmashDoor"]
    assert tree.nodes["d2"].params == {"count": 5} and tree.structure == "free"


def test_reactive_nodes_and_explicit_tags():
    tree = convert(SHARED / "06_navigation_reactive_memory.xml").tree
    nav = next(n for n in tree.nodes.values() if n.label == "navigation_subtree")
    assert (nav.kind, nav.memory) == ("sequence", False)  # ReactiveSequence: restarts every tick
    stuck = [n for n in tree.nodes.values() if n.name == "IsStuck"]
    assert {n.kind for n in stuck} == {"condition"}  # <Condition ID="IsStuck"/>
    holders = [n for n in tree.nodes.values() if n.role == "placeholder"]
    assert {n.label for n in holders} == {"SequenceWithMemory"}  # memory that survives failure: no counterpart
    assert {n.params.get("name") for n in holders} == {"navigate", "stuck_recovery"}


def test_parallel_counts_become_btuf_policies():
    tree = convert(SHARED / "08_parallel_thresholds.xml").tree
    assert tree.nodes["R0"].kind == "parallel" and tree.nodes["R0"].policy == 1  # 1 of 3, fails at 3 failures
    tree = convert(SHARED / "09_parallel_all.xml").tree
    assert tree.nodes["R0"].role == "placeholder" and tree.nodes["R0"].label == "ParallelAll"


def test_bt_cpp_3_files_and_their_leniencies():
    """v3: no BTCPP_format, SequenceStar, and comments full of dashes (`<!------>`)."""
    result = convert(SHARED / "v3" / "v3_t06_subtree_port_remapping.xml")
    assert any("read as BehaviorTree.CPP 3: SequenceStar as SequenceWithMemory" in n for n in result.notes)
    assert "SequenceWithMemory" in {n.label for n in result.tree.nodes.values()}
    tree = convert(SHARED / "v3" / "v3_t05_crossdoor.xml").tree  # <!--------> comments
    assert {n.kind for n in tree.nodes.values() if n.name == "IsDoorOpen"} == {"condition"}
    raw = convert(SHARED / "04_t14_subtree_model.xml").tree  # a raw && in an attribute
    code = [n.params["code"] for n in raw.nodes.values() if n.label == "ScriptCondition"]
    assert code == ["sub_in_value==42 && sub_in_name=='john'"]


def test_includes_are_followed_relative_to_each_file(tmp_path):
    tree = convert(SHARED / "15_include" / "parent_include_child_include_child.xml").tree
    assert [n.kind for n, _ in tree.walk()] == ["sequence", "sequence", "sequence", "sequence", "sequence"]
    assert len(tree.nodes) == 5  # three sequences and two AlwaysSuccess (empty sequences)


def test_the_strict_text_keeps_lines_and_escapes_what_tinyxml2_accepts():
    text = '<root>\n<!-- a -- b\n--->\n<A code="x && y < z" b=\'&amp;\'/>\n<B>&</B></root>'
    fixed = btcpp_import.strict(text)
    assert fixed.count("\n") == text.count("\n")
    assert 'code="x &amp;&amp; y &lt; z"' in fixed and "b='&amp;'" in fixed and "<B>&amp;</B>" in fixed
    assert "<!--" not in fixed


# --- from btuf and back ----------------------------------------------------------------


def test_import_starts_the_history_as_new_from_does(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert btuf("new", "pick.toml").exit_code == 0
    assert btuf("add-action", "pick.toml", "Wait").exit_code == 0
    assert btuf("export", "pick.toml", "-o", "pick.xml").exit_code == 0
    result = btuf("import", "pick.xml", "-o", "copy.toml")
    assert result.exit_code == 0 and result.stdout == ""
    assert (tmp_path / "copy.toml").read_text() == (tmp_path / "pick.toml").read_text().replace(
        'name = "pick"', 'name = "copy"')  # a guided tree again, ids and all
    log = [json.loads(line) for line in btuf("log", "copy.toml", "--json").stdout.splitlines()]
    assert [(e["op"], e["command"], e["from"]) for e in log] == [("new", "btuf import pick.xml --output copy.toml",
                                                                  "pick.xml")]
    assert json.loads(btuf("stats", "copy.toml", "--json").stdout)["ac"] == 1
    assert btuf("undo", "copy.toml").exit_code == 2  # nothing to undo: the import is its creation
    assert btuf("add-action", "copy.toml", "Wait").stdout == "a2\n"  # counters came along


def test_existing_tree_is_kept_unless_force(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert btuf("new", "t.toml").exit_code == 0
    assert btuf("export", "t.toml", "-o", "t.xml").exit_code == 0
    before = (tmp_path / "t.toml").read_bytes()
    result = btuf("import", "t.xml", "-o", "t.toml")
    assert result.exit_code == 2 and "already exists" in result.stderr
    assert (tmp_path / "t.toml").read_bytes() == before
    assert btuf("import", "t.xml", "-o", "t.toml", "--force", "--name", "other").exit_code == 0
    assert 'name = "other"' in (tmp_path / "t.toml").read_text()


def test_placeholders_are_reported_by_run_and_export_gives_them_back(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, '<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence>'
                    '<Script code="a:=1"/><WhileDoElse name="loop"><AlwaysSuccess/><Wait/><Wait/></WhileDoElse>'
                    '</Sequence></BehaviorTree></root>')
    assert btuf("import", "t.xml", "-o", "t.toml").exit_code == 2
    assert btuf("import", "t.xml", "-o", "t.toml", "--allow-unknown").exit_code == 0
    run = btuf("run", "t.toml", "--simulator", "null")
    assert run.exit_code == 2 and "placeholder for BehaviorTree.CPP's Script" in run.stderr
    text = btuf("export", "t.toml").stdout
    assert '<Script code="a:=1"' in text and '<WhileDoElse name="loop"' in text
    assert '<Control ID="WhileDoElse"/>' not in text  # a BT.CPP built-in: Groot2 knows it


# --- bad input --------------------------------------------------------------------------

BOMB = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
]>
<root BTCPP_format="4"><BehaviorTree ID="A"><Sequence name="&lol3;"><AlwaysSuccess/></Sequence></BehaviorTree></root>
"""
EXTERNAL = """<?xml version="1.0"?>
<!DOCTYPE root [<!ENTITY x SYSTEM "file:///etc/passwd">]>
<root BTCPP_format="4"><BehaviorTree ID="A"><Sequence name="&x;"><AlwaysSuccess/></Sequence></BehaviorTree></root>
"""
TREE = '<BehaviorTree ID="{0}"><Sequence><AlwaysSuccess/></Sequence></BehaviorTree>'


@pytest.mark.parametrize("text, args, needle", [
    ("hello, not XML", (), "not XML: syntax error"),
    ("\x89PNG\r\n", (), "not XML"),
    ('<foo/>', (), "the top element is <foo>, not <root>"),
    ('<root BTCPP_format="4"/>', (), "no <BehaviorTree>"),
    ('<root><BehaviorTree ID="A"><SubTree ID="B"/></BehaviorTree>'
     '<BehaviorTree ID="B"><Sequence><SubTree ID="A"/></Sequence></BehaviorTree></root>',
     ("--tree", "A"), "recursive SubTree: A → B → A"),
    ('<root><include path="missing.xml"/>' + TREE.format("A") + '</root>', (), "missing.xml does not exist"),
    ('<root main_tree_to_execute="Z">' + TREE.format("A") + '</root>', (), "names 'Z', which is not a tree"),
    ('<root>' + TREE.format("A") + '</root>', ("--tree", "Q"), "no tree 'Q' (its trees: A)"),
    ('<root>' + TREE.format("A") + TREE.format("B") + '</root>', (), "choose one with --tree ID"),
    ('<root>' + TREE.format("A") + TREE.format("A") + '</root>', (), "a second tree with ID 'A'"),
    ('<root><BehaviorTree ID="A"><Sequence/><Sequence/></BehaviorTree></root>', (), "exactly one child"),
    ('<root><BehaviorTree ID="A"><SubTree ID="Nope"/></BehaviorTree></root>', (), "SubTree 'Nope' is not a tree"),
    ('<root><include path="t.xml"/>' + TREE.format("A") + '</root>', (), "include cycle"),
    ('<root><include ros_pkg="nav2" path="x.xml"/>' + TREE.format("A") + '</root>', (), "needs ROS"),
    (BOMB, (), "entity declarations are not allowed"),
    (EXTERNAL, (), "entity declarations are not allowed"),
    ('<root _btuf_format="9">' + TREE.format("A") + '</root>', (), "written by a newer btuf"),
    ('<root><BehaviorTree ID="A"><Sequence foo="1"><AlwaysSuccess/></Sequence></BehaviorTree></root>', (),
     "ports the node does not declare: Sequence.foo (line 1)"),
    ('<root><BehaviorTree ID="A"><Wait tick="3"/></BehaviorTree></root>', (), "Wait.tick"),
    ('<root><BehaviorTree ID="A"><Wait ticks="three"/></BehaviorTree></root>', (), "Wait.ticks=three"),
    ('<root _btuf_format="1"><BehaviorTree ID="A"><Wait _btuf_id="a1" _btuf_plugin="builtin" _btuf_params=\''
     + "[" * 100000 + "]" * 100000 + '\'/></BehaviorTree></root>', (), "t.xml:1: _btuf_params: nested too deeply"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, monkeypatch, text, args, needle):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.xml").write_bytes(text.encode("utf-8", "surrogateescape"))
    result = btuf("import", "t.xml", "-o", "t.toml", *args)
    assert result.exit_code == 2, result.stderr
    assert result.stderr.startswith("btuf: error: ") and result.stderr.count("\n") == 1
    assert needle in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.xml"]


def test_a_folder_or_a_missing_file_is_bad_input(tmp_path):
    assert "no such XML file" in btuf("import", tmp_path / "none.xml", "-o", tmp_path / "t.toml").stderr
    (tmp_path / "d.xml").mkdir()
    result = btuf("import", tmp_path / "d.xml", "-o", tmp_path / "t.toml")
    assert result.exit_code == 2 and "is a folder" in result.stderr


def test_deep_nesting_is_refused_not_a_crash(tmp_path):
    deep = "<Inverter>" * 600 + "<AlwaysSuccess/>" + "</Inverter>" * 600
    path = write(tmp_path, f'<root><BehaviorTree ID="A">{deep}</BehaviorTree></root>')
    result = btuf("import", path, "-o", tmp_path / "t.toml")
    assert result.exit_code == 2 and "levels deep" in result.stderr


def test_an_installed_btuf_imports_too(btuf, tmp_path):
    """Through the console script: the subpackage and defusedxml are installed with btuf."""
    (tmp_path / "t.xml").write_text('<root><BehaviorTree ID="A"><Sequence><Wait ticks="2"/></Sequence>'
                                    '</BehaviorTree></root>')
    proc = btuf("import", "t.xml", "-o", "t.toml")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "" and btuf("run", "t.toml", "--simulator", "null").returncode == 0
