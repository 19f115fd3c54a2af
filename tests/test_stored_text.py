"""Text a user gives that lands in the tree file (a tree's name, a label, a branch's name,
the file an attached branch came from, a string parameter) is stored so that btuf reads
the file back with the same value, or refused (exit 2, one line) before anything is
written: no command writes a tree that btuf then refuses to read."""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from btuf_cli.document import params, store
from btuf_testing import run_btuf

#: Any text, with the characters that TOML, JSON, shells and btuf's own checks treat specially mixed in.
TEXT = st.text(st.one_of(st.sampled_from(list("ab =#[]\"'\\.\t\n\r\x00\x1b\x7f\x85\u2028\U0001f916")),
                         st.characters(exclude_categories=[])), max_size=12)
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def files(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir() if p.is_file()}


def stored_or_refused(folder: Path, argv: list, tree: Path, read):
    """Run ``argv``: either it succeeds and ``read(tree as btuf loads it)`` comes back, or it
    is exit 2 with one line and every file in ``folder`` kept as it was."""
    before = files(folder)
    code, out, err = run_btuf(*argv)
    if code == 0:
        assert run_btuf("log", tree)[0] == 0  # the history, which holds the command line, reads back too
        return read(store.load(tree))
    assert code == 2, (code, out, err)
    assert err.startswith("btuf: error: ") and err.count("\n") == 1, err
    assert files(folder) == before
    return None


def fresh(tmp_path: Path, *trees: str) -> Path:
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    for name in trees:
        assert run_btuf("new", folder / name)[0] == 0
    return folder


@SETTINGS
@given(text=TEXT)
def test_a_trees_name(tmp_path, text):
    folder = fresh(tmp_path)
    tree = folder / "t.toml"
    got = stored_or_refused(folder, ["new", tree, "--name", text], tree, lambda t: t.name)
    assert got in (None, text or "t")  # an empty --name is the default, the file's stem


@SETTINGS
@given(text=TEXT)
def test_a_control_nodes_label(tmp_path, text):
    folder = fresh(tmp_path, "t.toml")
    tree = folder / "t.toml"
    got = stored_or_refused(folder, ["add-node", tree, "sequence", "--label", text], tree,
                            lambda t: [n.name for n in t.nodes.values() if n.kind == "sequence" and n.role is None])
    assert got in (None, [text or "sequence"])  # a sequence's label is its name; an empty one is the kind


@SETTINGS
@given(text=TEXT)
def test_an_attached_branchs_name(tmp_path, text):
    folder = fresh(tmp_path, "t.toml", "o.toml")
    tree = folder / "t.toml"
    got = stored_or_refused(folder, ["attach", tree, folder / "o.toml", "--name", text], tree,
                            lambda t: [n.label for n in t.nodes.values() if n.role == "attached"])
    assert got in (None, [text or "o"])  # an empty --name is the default, OTHER's name


@SETTINGS
@given(text=TEXT.filter(lambda s: "/" not in s and "\x00" not in s and s not in ("", ".", "..")
                        and len(s.encode("utf-8", "surrogatepass")) < 200))
def test_the_file_an_attached_branch_came_from(tmp_path, text):
    folder = fresh(tmp_path, "t.toml", "o.toml")
    try:
        other = folder / f"{text}.toml"
        (folder / "o.toml").rename(other)
    except (OSError, UnicodeEncodeError):
        return  # a name this file system cannot hold
    tree = folder / "t.toml"
    got = stored_or_refused(folder, ["attach", tree, other], tree,
                            lambda t: [n.source for n in t.nodes.values() if n.role == "attached"])
    assert got in (None, [str(other)])


@SETTINGS
@given(text=TEXT)
def test_a_string_parameter(tmp_path, text):
    folder = fresh(tmp_path, "t.toml")
    tree = folder / "t.toml"
    got = stored_or_refused(folder, ["add-action", tree, "SetFact", "--param", f"fact={text}"], tree,
                            lambda t: [n.params.get("fact") for n in t.nodes.values() if n.name.endswith("SetFact")])
    typed = params.parse_value(text.strip())  # as --param types it: `3` is a number, `"x"` the string x
    assert got in (None, [params.coerce(typed, "str", "fact", "SetFact")])


@pytest.mark.parametrize("name", ["a\nb.toml", "tab\there.toml", "esc\x1b.toml"])
def test_a_source_file_name_with_a_control_character_is_refused_naming_the_fix(tmp_path, name):
    folder = fresh(tmp_path, "t.toml")
    assert run_btuf("new", folder / name, "--name", "other")[0] == 0
    before = files(folder)
    code, _, err = run_btuf("attach", folder / "t.toml", folder / name)
    assert code == 2 and "rename the file" in err and err.count("\n") == 1, err
    assert files(folder) == before
    assert run_btuf("show", folder / "t.toml")[0] == 0


def test_an_edit_never_stores_a_node_that_reading_back_would_refuse():
    from dataclasses import replace

    from btuf_cli.document import edits, model
    from btuf_cli.errors import BtufError

    before = edits.new_guided("t")
    bad = before.with_nodes({"S1": replace(before.nodes["S1"], label="two\nlines")})
    with pytest.raises(BtufError, match=r"the edit: node S1's label contains the control character"):
        model.check_changes(before, bad)
    model.check_changes(before, before)  # nothing changed, nothing to refuse
