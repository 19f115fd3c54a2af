"""The editing commands through Typer's CliRunner: stdout ids only, one-line errors, exit 2, bytes kept."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from btuf_cli.cli import app

runner = CliRunner()


def btuf(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture
def tree(tmp_path):
    path = tmp_path / "pick.toml"
    assert btuf("new", path, "--name", "pick-and-place").exit_code == 0
    return path


def test_new_writes_guided_structure_and_refuses_overwrite(tree):
    data = json.loads(btuf("show", tree, "--json").stdout)
    assert data["name"] == "pick-and-place"
    root = data["root"]
    assert [root["id"], root["kind"]] == ["R0", "fallback"]
    assert [c["id"] for c in root["children"]] == ["S0", "I0"]
    before = tree.read_bytes()
    result = btuf("new", tree)
    assert result.exit_code == 2 and "already exists" in result.stderr
    assert tree.read_bytes() == before
    assert btuf("new", tree, "--force", "--name", "other").exit_code == 0
    assert 'name = "other"' in tree.read_text()


def test_name_defaults_to_file_stem(tmp_path):
    btuf("new", tmp_path / "place-further.toml")
    assert 'name = "place-further"' in (tmp_path / "place-further.toml").read_text()


def test_edits_print_only_new_ids(tree):
    assert btuf("add-condition", tree, "FactHolds?").stdout == "c1\n"
    assert btuf("add-action", tree, "Wait").stdout == "a1\n"
    result = btuf("chain", tree, "--condition", "FactHolds", "--action", "SetFact", "--action", "Wait", "--at", "0")
    assert result.stdout.split() == ["bc1", "c2", "bs1", "a2", "a3"]
    assert btuf("remove", tree, "bc1").stdout == ""


def test_show_json_has_required_keys(tree):
    btuf("add-condition", tree, "FactHolds")
    btuf("add-action", tree, "Wait", "--param", "ticks=3")
    data = json.loads(btuf("show", tree, "--json").stdout)

    def walk(node):
        assert {"id", "kind", "name", "children"} <= set(node)
        assert node["kind"] in ("sequence", "fallback", "parallel", "decorator", "action", "condition")
        yield node
        for child in node["children"]:
            yield from walk(child)

    nodes = {n["id"]: n for n in walk(data["root"])}
    assert nodes["c1"]["name"] == "FactHolds?"
    assert nodes["a1"]["params"] == {"ticks": 3}


def test_show_prints_thesis_symbols(tree):
    btuf("add-condition", tree, "FactHolds")
    out = btuf("show", tree).stdout
    assert "? root" in out and "→ behaviour" in out and "FactHolds? [c1]" in out


@pytest.mark.parametrize(
    "args, message",
    [
        (("add-action", "{tree}", "Wait", "--at", "3"), "out of range"),
        (("add-action", "{tree}", "Wait", "--param", "ticks"), "expected key=value"),
        (("add-action", "{tree}", "Wait", "--param", "ticks=abc"), "must be an integer"),
        (("add-action", "{tree}", "Wait", "--param", "nope=1"), "no parameter 'nope'"),
        (("add-action", "{tree}", "Wiat"), "did you mean Wait"),
        (("add-action", "{tree}", "FactHolds"), "is a condition"),
        (("add-action", "{tree}", "Wait", "--in", "zz9"), "no node 'zz9'"),
        (("add-condition", "{tree}", "Wait"), "is a skill"),
        (("remove", "{tree}", "S1"), "guided structure"),
        (("remove", "{tree}", "I0"), "guided structure"),
        (("remove", "{tree}", "R0"), "root"),
        (("remove", "{tree}", "a99"), "no node"),
        (("chain", "{tree}", "--condition", "FactHolds", "--action", "Wait", "--replace", "c1"), "action or a branch"),
        (("attach", "{tree}", "{tree}"), "into itself"),
        (("attach", "{tree}", "{missing}"), "no such file"),
        (("add-node", "{tree}", "blob"), "unknown node kind"),
        (("add-node", "{tree}", "timeout"), "needs --duration"),
        (("add-node", "{tree}", "parallel", "--policy", "most"), "--policy"),
    ],
)
def test_bad_input_exit_2_one_line_file_unchanged(tree, tmp_path, args, message):
    btuf("add-condition", tree, "FactHolds")
    before = tree.read_bytes()
    log_before = (tmp_path / ".pick.toml.history").read_bytes()
    filled = [a.format(tree=tree, missing=tmp_path / "missing.toml") for a in args]
    result = btuf(*filled)
    assert result.exit_code == 2, result.output
    assert message in result.stderr
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("btuf: error: ")
    assert result.stdout == ""
    assert tree.read_bytes() == before
    assert (tmp_path / ".pick.toml.history").read_bytes() == log_before


@pytest.mark.parametrize(
    "content, message",
    [(None, "no such file"), ("x = [", "not valid TOML"), ("title = 'x'\n", "not a btuf tree"), ("format = 7\nnodes = {}\n", "newer btuf"),
     ("x = " + "[" * 100000 + "]" * 100000 + "\n", "not valid TOML: nested too deeply"),
     ("x = " + "{a = " * 5000 + "1" + "}" * 5000 + "\n", "not valid TOML: nested too deeply"),
     ("format = " + "9" * 5000 + "\nnodes = {}\n", "not valid TOML: a number of too many digits")],
)
def test_bad_tree_files(tmp_path, content, message):
    path = tmp_path / "t.toml"
    if content is not None:
        path.write_text(content)
    result = btuf("add-action", path, "Wait")
    assert result.exit_code == 2 and message in result.stderr
    if content is not None:
        assert path.read_text() == content


def test_undo_back_to_creation_is_byte_identical(tree):
    versions = [tree.read_bytes()]
    for args in (("add-condition", tree, "FactHolds"), ("add-action", tree, "Wait"), ("chain", tree, "-c", "FactHolds", "-a", "SetFact", "--replace", "a1")):
        assert btuf(*args).exit_code == 0
        versions.append(tree.read_bytes())
    for expected in reversed(versions[:-1]):
        assert btuf("undo", tree).exit_code == 0
        assert tree.read_bytes() == expected
    result = btuf("undo", tree)
    assert result.exit_code == 2 and "nothing to undo" in result.stderr
    assert tree.read_bytes() == versions[0]


def test_undo_reads_a_history_written_by_btuf_0_1_0(tree, tmp_path):
    """0.1.0 recorded each edit's result as a SHA-256 digest; undo still tells a hand edit."""
    import hashlib

    before = tree.read_bytes()
    assert btuf("add-action", tree, "Wait").exit_code == 0
    history = tmp_path / ".pick.toml.history"
    entries = [json.loads(line) for line in history.read_text().splitlines()]
    for entry in entries:
        entry["after"] = hashlib.sha256(tree.read_bytes() if entry["op"] == "edit" else before).hexdigest()
    history.write_text("".join(json.dumps(e) + "\n" for e in entries))
    edited = tree.read_text()
    tree.write_text(edited + "# by hand\n")
    result = btuf("undo", tree)
    assert result.exit_code == 2 and "changed outside btuf" in result.stderr
    tree.write_text(edited)
    assert btuf("undo", tree).exit_code == 0 and tree.read_bytes() == before


def test_log_lists_edits_and_stats_counts_them(tree):
    btuf("add-action", tree, "Wait", "--param", "ticks=2")
    btuf("add-condition", tree, "FactHolds")
    btuf("undo", tree)
    lines = btuf("log", tree).stdout.splitlines()
    assert len(lines) == 4
    assert "add-action" in lines[1] and "--param ticks=2" in lines[1] and "undo" in lines[3]
    entries = [json.loads(line) for line in btuf("log", tree, "--json").stdout.splitlines()]
    assert [e["op"] for e in entries] == ["new", "edit", "edit", "undo"]
    stats = json.loads(btuf("stats", tree, "--json").stdout)
    assert stats["ac"] == 3 and stats["rc"] == 0 and stats["tbtn"] == 7 and stats["depth"] == 5
    assert set(stats) >= {"tbtn", "ac", "rc", "depth", "kinds"}


def test_deleting_history_loses_only_undo(tree, tmp_path):
    btuf("add-action", tree, "Wait")
    (tmp_path / ".pick.toml.history").unlink()
    assert btuf("show", tree).exit_code == 0
    assert btuf("add-action", tree, "Wait").stdout == "a2\n"
    assert btuf("undo", tree).exit_code == 0
    result = btuf("undo", tree)
    assert result.exit_code == 2 and "nothing to undo" in result.stderr


def test_free_tree_commands(tmp_path):
    path = tmp_path / "f.toml"
    assert btuf("new", path, "--free", "--root", "fallback").exit_code == 0
    assert btuf("add-node", path, "sequence", "--in", "R0").stdout == "sq1\n"
    assert btuf("add-node", path, "retry", "--in", "sq1", "--count", "3").stdout == "d1\n"
    assert btuf("add-action", path, "Wait", "--in", "d1").stdout == "a1\n"
    assert btuf("add-node", path, "parallel", "--in", "R0", "--policy", "2").stdout == "pl1\n"
    result = btuf("add-action", path, "Wait")
    assert result.exit_code == 2 and "--in" in result.stderr
    data = json.loads(btuf("show", path, "--json").stdout)
    assert data["structure"] == "free"
    assert [c["kind"] for c in data["root"]["children"]] == ["sequence", "parallel"]


def test_version():
    result = btuf("--version")
    assert result.exit_code == 0 and result.stdout.startswith("btuf ")


def test_new_from_copies_a_saved_tree_and_counts_as_one_action(tree, tmp_path):
    btuf("add-action", tree, "Wait")
    copy = tmp_path / "copy.toml"
    assert btuf("new", copy, "--from", tree).exit_code == 0
    assert btuf("show", copy).stdout == btuf("show", tree).stdout.replace("pick-and-place", "copy")
    assert btuf("add-action", copy, "Wait").stdout == "a2\n"  # ids continue, never reused
    stats = json.loads(btuf("stats", copy, "--json").stdout)
    assert stats["ac"] == 2
    result = btuf("new", tmp_path / "x.toml", "--from", tmp_path / "nope.toml")
    assert result.exit_code == 2 and "no such file" in result.stderr
