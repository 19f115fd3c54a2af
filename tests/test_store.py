"""The tree file: canonical TOML, validation, atomic writes, history and undo."""

from __future__ import annotations

import os
import stat

import pytest

from btuf_cli.document import edits, history, store, transaction
from btuf_cli.document.cache import fingerprint
from btuf_cli.errors import BtufError


def sample():
    tree = edits.new_guided("pick")
    tree, _ = edits.add_leaf(tree, "condition", "Placed")
    tree, _ = edits.add_leaf(tree, "action", "Reach", {"speed": 0.5})
    tree, _ = edits.chain(tree, "Removed", [("Remove", {})], at=0)
    return tree


def test_round_trip_is_byte_identical():
    text = store.dumps(sample())
    assert store.dumps(store.loads(text)) == text
    assert text.startswith(store.HEADER)
    assert "format = 1" in text


def test_require_goal_setting_round_trips_and_old_files_keep_their_bytes():
    from dataclasses import replace

    text = store.dumps(sample())
    assert "require_goal" not in text and store.loads(text).require_goal is None
    on = store.dumps(replace(sample(), require_goal=True))
    assert on == text.replace('root = "R0"\n', 'root = "R0"\nrequire_goal = true\n')
    assert store.loads(on).require_goal is True and store.dumps(store.loads(on)) == on
    off = text.replace('root = "R0"\n', 'root = "R0"\nrequire_goal = false\n')  # written by hand
    assert store.loads(off).require_goal is False and store.dumps(store.loads(off)) == off


def test_file_lists_nodes_in_tick_order_and_has_no_timestamps():
    text = store.dumps(sample())
    order = [line for line in text.splitlines() if line.startswith("[nodes.") and ".params" not in line]
    assert order == [f"[nodes.{i}]" for i in ("R0", "S0", "F0", "c1", "S1", "bc1", "c2", "bs1", "a2", "a1", "I1", "I0")]
    assert "20" not in text.split("[nodes.")[0].replace("format", "")  # no dates in the header part


@pytest.mark.parametrize(
    "text, message",
    [
        ("x = ", "not valid TOML"),
        ("a = 1\n", "not a btuf tree"),
        ("format = 99\nnodes = {}\n", "newer btuf"),
        ('format = 1\nname = "t"\nstructure = "guided"\nroot = "R0"\nnodes = {}\n', "root 'R0' is not a node"),
        ('format = 1\nname = "t"\nstructure = "guided"\nroot = "R0"\nextra = 1\nnodes = {}\n', "unknown key 'extra'"),
        ('format = 1\nname = "t"\nstructure = "guided"\nroot = "R0"\nrequire_goal = "yes"\nnodes = {}\n',
         "'require_goal' must be true or false"),
        (
            'format = 1\nname = "t"\nstructure = "free"\nroot = "R0"\n[nodes.R0]\nkind = "sequence"\nname = "s"\nchildren = ["x"]\n',
            "not a node",
        ),
        (
            'format = 1\nname = "t"\nstructure = "free"\nroot = "R0"\n[nodes.R0]\nkind = "sequence"\nname = "s"\nchildren = ["R0"]\n',
            "appears twice",
        ),
        (
            'format = 1\nname = "t"\nstructure = "free"\nroot = "R0"\n[nodes.R0]\nkind = "blob"\nname = "s"\n',
            "unknown kind",
        ),
        (
            'format = 1\nname = "t"\nstructure = "free"\nroot = "R0"\n[nodes.R0]\nkind = "sequence"\nname = "s"\n[nodes.z]\nkind = "action"\nname = "A"\n',
            "not reachable",
        ),
        (
            'format = 1\nname = "t"\nstructure = "free"\nroot = "R0"\n[nodes.R0]\nkind = "sequence"\nname = 3\n',
            "wrong type",
        ),
    ],
)
def test_bad_files_give_one_line_errors(text, message):
    with pytest.raises(BtufError, match=message) as info:
        store.loads(text, "t.toml")
    assert "\n" not in str(info.value)
    assert str(info.value).startswith("t.toml: ")


def test_atomic_write_keeps_mode_and_leaves_no_temp(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text("old")
    os.chmod(path, 0o640)
    store.write_atomic(path, "new")
    assert path.read_text() == "new"
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["t.toml"]


def _new(path, text):
    with transaction.changing(path) as tx:
        tx.commit(text, {"op": "new", "command": "new"}, None)


def _edit(path, text, command="edit"):
    with transaction.changing(path) as tx:
        before = tx.read()
        tx.commit(text, history.edit_entry(command, [], before, text), before)


def _undo(path, force=False):
    with transaction.changing(path) as tx:
        current = tx.read()
        before, entry = history.undo(tx.path, current, force)
        tx.commit(before, entry, current)
        return before


def test_undo_restores_each_previous_version(tmp_path):
    path = tmp_path / "t.toml"
    tree = edits.new_guided("t")
    versions = [store.dumps(tree)]
    _new(path, versions[0])
    for name in ("A", "B", "C"):
        tree, _ = edits.add_leaf(tree, "action", name)
        versions.append(store.dumps(tree))
        _edit(path, versions[-1], f"add {name}")
    for expected in reversed(versions[:-1]):
        assert _undo(path) == expected
        assert path.read_text() == expected
    with pytest.raises(BtufError, match="nothing to undo"):
        _undo(path)


def test_undo_refuses_to_lose_a_hand_edit(tmp_path):
    path = tmp_path / "t.toml"
    text = store.dumps(edits.new_guided("t"))
    _new(path, text)
    tree, _ = edits.add_leaf(edits.new_guided("t"), "action", "A")
    _edit(path, store.dumps(tree), "add A")
    path.write_text(store.dumps(tree) + "# hand edit\n")
    with pytest.raises(BtufError, match="changed outside btuf"):
        _undo(path)
    assert _undo(path, force=True) == text


def test_an_edit_that_never_landed_is_dropped(tmp_path):
    """A writer killed between recording and replacing leaves the old file and an entry
    naming it as prior: readers skip that entry, the next writer cuts it off."""
    path = tmp_path / "t.toml"
    v0 = store.dumps(edits.new_guided("t"))
    _new(path, v0)
    t1, _ = edits.add_leaf(edits.new_guided("t"), "action", "A")
    v1 = store.dumps(t1)
    _edit(path, v1, "add A")
    t2, _ = edits.add_leaf(t1, "action", "B")
    entry = history.edit_entry("add B", [], v1, store.dumps(t2))
    entry.update(prior=fingerprint(v1), after=fingerprint(store.dumps(t2)))
    history.append(path, entry)  # the tree file was never replaced
    assert [e.get("command") for e in history.entries(path)] == ["new", "add A"]
    assert _undo(path) == v0
    assert "add B" not in history.path_for(path).read_text()


def test_a_torn_history_line_from_a_killed_command_is_ignored_and_cut(tmp_path):
    path = tmp_path / "t.toml"
    v0 = store.dumps(edits.new_guided("t"))
    _new(path, v0)
    t1, _ = edits.add_leaf(edits.new_guided("t"), "action", "A")
    _edit(path, store.dumps(t1), "add A")
    log = history.path_for(path)
    with open(log, "a", encoding="utf-8") as handle:
        handle.write('{"op":"edit","command":"add B","bef')  # killed mid-append
    assert [e["op"] for e in history.entries(path)] == ["new", "edit"]
    t2, _ = edits.add_leaf(t1, "action", "C")
    _edit(path, store.dumps(t2), "add C")
    assert log.read_text().endswith("\n") and "add B" not in log.read_text()
    for expected in (store.dumps(t1), v0):
        assert _undo(path) == expected


def test_a_whole_last_line_without_its_newline_is_kept(tmp_path):
    path = tmp_path / "t.toml"
    v0 = store.dumps(edits.new_guided("t"))
    _new(path, v0)
    t1, _ = edits.add_leaf(edits.new_guided("t"), "action", "A")
    _edit(path, store.dumps(t1), "add A")
    log = history.path_for(path)
    log.write_bytes(log.read_bytes().rstrip(b"\n"))  # a hand edit or another tool
    t2, _ = edits.add_leaf(t1, "action", "B")
    _edit(path, store.dumps(t2), "add B")
    assert [e.get("command") for e in history.entries(path)] == ["new", "add A", "add B"]
    assert _undo(path) == store.dumps(t1) and _undo(path) == v0


def test_large_trees_store_diffs_that_undo_exactly(tmp_path):
    """A history grows with the change, not with the tree."""
    path = tmp_path / "big.toml"
    tree = edits.new_guided("big")
    for i in range(3000):
        tree, _ = edits.add_leaf(tree, "action", "Wait", {"ticks": i})
    versions = [store.dumps(tree)]
    assert len(versions[0]) > history.DIFF_MIN_BYTES
    _new(path, versions[0])
    for at in (0, 1500, None):
        tree, _ = edits.add_leaf(tree, "action", "Grasp", {}, at)
        versions.append(store.dumps(tree))
        _edit(path, versions[-1])
    assert history.path_for(path).stat().st_size < len(versions[0]) + 4000
    for expected in reversed(versions[:-1]):
        assert _undo(path) == expected


def test_restored_nodes_equal_constructed_ones():
    """Node.restore (used when reading) must fill every field Node() would."""
    import dataclasses

    from btuf_cli.document.model import Node

    fields = {"kind": "action", "name": "Wait", "params": {"ticks": 2}, "role": None}
    assert Node.restore("a1", fields) == Node(id="a1", **fields)
    bare = Node.restore("a2", {"kind": "action", "name": "Wait"})
    assert bare == Node("a2", "action", "Wait")
    assert vars(bare).keys() == {f.name for f in dataclasses.fields(Node)}
    assert bare.params is not Node.restore("a3", {"kind": "action", "name": "Wait"}).params
