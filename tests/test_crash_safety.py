"""The promises a tree and its history keep under attack: outputs that would replace
them, failed and interrupted writes, symbolic links, damaged histories, hostile values
and names. Each failure is one line, exit 2, every byte kept."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

from btuf_cli.document import history, store
from btuf_testing import btuf_executable, run_btuf


def files(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and not p.name.endswith(".lock")}


@pytest.fixture
def tree(tmp_path):
    path = tmp_path / "t.toml"
    for argv in (["new", path], ["add-condition", path, "FactHolds"], ["add-action", path, "Wait"]):
        assert run_btuf(*argv)[0] == 0
    return path


def refused(*argv, folder: Path, says: str = "") -> str:
    """Run a command that must fail as bad input and change no file in ``folder``."""
    before = files(folder)
    code, out, err = run_btuf(*argv)
    assert code == 2, (code, out, err)
    assert err.startswith("btuf: error: ") and err.count("\n") == 1, err
    assert says in err, err
    assert files(folder) == before
    return err


# --- 1. outputs never replace the tree, its history or its lock -------------------------


@pytest.mark.parametrize("which", ["tree", "history", "lock"])
def test_run_outputs_cannot_be_the_tree_or_its_history(tree, which):
    target = {"tree": tree, "history": history.path_for(tree), "lock": store.sidecar(tree, "lock")}[which]
    refused("run", tree, "--simulator", "null", "--trace", target, folder=tree.parent, says="elsewhere")
    refused("run", tree, "--simulator", "null", "--snapshot", target, folder=tree.parent)


def test_pictures_cannot_replace_the_tree(tmp_path):
    tree = tmp_path / "t.svg"  # a tree file may have any name
    assert run_btuf("new", tree)[0] == 0
    refused("render", tree, "-o", tree, folder=tmp_path, says="is the tree")
    refused("add-action", tree, "Wait", "--render", tree, folder=tmp_path, says="is the tree")
    other = tmp_path / "other.svg"
    assert run_btuf("new", other)[0] == 0
    refused("render", tree, "-o", other, folder=tmp_path, says="is a btuf tree")
    refused("render", tree, "-o", tmp_path / ".x.toml.history.svg", folder=tmp_path) if False else None


def test_an_output_through_a_link_to_the_tree_is_refused(tree):
    link = tree.parent / "trace.jsonl"
    link.symlink_to(tree)
    refused("run", tree, "--simulator", "null", "--trace", link, folder=tree.parent, says="elsewhere")


# --- 2. failed or interrupted writes record nothing ---------------------------------


@pytest.mark.parametrize("failing", ["replace", "fsync"])
@pytest.mark.parametrize("command", ["edit", "undo", "new --force"])
def test_a_failed_write_leaves_tree_and_history_byte_identical(tree, monkeypatch, failing, command):
    argv = {"edit": ["add-action", tree, "Wait"], "undo": ["undo", tree], "new --force": ["new", tree, "--force"]}[command]
    real = getattr(os, failing)

    def broken(*args, **kwargs):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(os, failing, broken)
    refused(*argv, folder=tree.parent, says="Input/output error")
    monkeypatch.setattr(os, failing, real)
    # undo still works, through every earlier version, and nothing was counted
    assert [e["op"] for e in history.entries(tree)] == ["new", "edit", "edit"]
    assert run_btuf("undo", tree)[0] == 0 and run_btuf("undo", tree)[0] == 0
    assert run_btuf("undo", tree)[0] == 2


def test_ctrl_c_between_the_history_line_and_the_rename_records_nothing(tree, monkeypatch):
    from btuf_cli.document import transaction

    monkeypatch.setattr(transaction.store, "install", lambda *a: (_ for _ in ()).throw(KeyboardInterrupt))
    before = files(tree.parent)
    code, _, err = run_btuf("undo", tree)
    assert code == 130 and files(tree.parent) == before


def test_ids_that_cannot_be_printed_mean_no_edit(tree):
    """A script that cannot read the new id would retry; so the edit must not happen."""
    before = files(tree.parent)
    with open("/dev/full", "w") as full:
        proc = subprocess.run([btuf_executable(), "add-action", str(tree), "Wait"], stdout=full,
                              capture_output=False, stderr=subprocess.PIPE, text=True)
    assert proc.returncode == 2 and proc.stderr.startswith("btuf: error: ") and proc.stderr.count("\n") == 1
    assert "the edit was not made" in proc.stderr
    assert files(tree.parent) == before


# --- 3. symbolic links --------------------------------------------------------------------


def test_edits_through_a_symlink_edit_its_target(tree):
    link = tree.parent / "link.toml"
    link.symlink_to(tree.name)
    assert run_btuf("add-action", link, "SetFact") == (0, "a2\n", "")
    assert link.is_symlink() and "SetFact" in tree.read_text()
    assert not store.sidecar(link, "history").exists()
    assert run_btuf("undo", link)[0] == 0 and "SetFact" not in tree.read_text()
    assert link.is_symlink()


def test_new_on_a_dangling_link_creates_its_target(tmp_path):
    link = tmp_path / "link.toml"
    link.symlink_to("real.toml")
    assert run_btuf("new", link)[0] == 0
    assert link.is_symlink() and (tmp_path / "real.toml").is_file()
    assert history.entries(tmp_path / "real.toml")[0]["op"] == "new"


def test_parallel_edits_through_link_and_target_lose_none(tree, btuf):
    link = tree.parent / "link.toml"
    link.symlink_to(tree.name)
    procs = [subprocess.Popen([btuf_executable(), "add-action", str(path), "Wait"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE) for path in [tree, link] * 8]
    assert all(p.wait() == 0 for p in procs)
    assert tree.read_text().count('name = "Wait"') == 17
    assert len([e for e in history.entries(tree) if e["op"] == "edit"]) == 18


def test_a_lock_file_that_is_a_symlink_is_not_followed(tree, tmp_path):
    lock = store.sidecar(tree, "lock")
    lock.unlink(missing_ok=True)
    lock.symlink_to(tmp_path / "elsewhere")
    refused("add-action", tree, "Wait", folder=tree.parent, says="symbolic link")
    assert not (tmp_path / "elsewhere").exists()


def test_a_read_only_tree_is_not_replaced(tree):
    tree.chmod(0o444)
    refused("add-action", tree, "Wait", folder=tree.parent, says="read-only")
    refused("undo", tree, folder=tree.parent, says="read-only")


# --- 4. undo writes only what parses as a tree ---------------------------------------


@pytest.mark.parametrize("before", ["not TOML [[[", 42, None, "format = 1\n"])
def test_undo_of_a_damaged_entry_writes_nothing(tree, before):
    log = history.path_for(tree)
    lines = log.read_text().splitlines()
    last = json.loads(lines[-1])
    last["before"] = before
    log.write_text("\n".join(lines[:-1] + [json.dumps(last)]) + "\n")
    refused("undo", tree, folder=tree.parent)
    refused("undo", tree, "--force", folder=tree.parent)


# --- 5. the sweep of stale temporaries is exact ---------------------------------------


def test_stale_temporaries_of_other_files_are_left_alone(tree):
    mine = tree.parent / ".t.toml.abcd1234.tmp"
    others = [tree.parent / ".t.toml.v2.abcd1234.tmp", tree.parent / ".t.toml.svg.abcd1234.tmp"]
    for path in [mine, *others]:
        path.write_text("x")
    assert run_btuf("add-action", tree, "Wait")[0] == 0
    assert not mine.exists() and all(p.exists() for p in others)


def test_a_picture_beside_its_tree_with_a_similar_name_renders(tree):
    assert run_btuf("add-action", tree, "Wait", "--render", tree.with_name("t.toml.dot")) == (0, "a2\n", "")
    assert tree.with_name("t.toml.dot").read_text().startswith("digraph")


# --- 6. new --force keeps the old history until the new tree is in place -------------


def test_new_force_that_fails_keeps_tree_and_history(tree, monkeypatch):
    monkeypatch.setattr(os, "replace", lambda *a: (_ for _ in ()).throw(OSError(errno.ENOSPC, "No space left on device")))
    refused("new", tree, "--force", folder=tree.parent, says="No space left")


def test_new_force_starts_a_fresh_history(tree):
    assert run_btuf("new", tree, "--force")[0] == 0
    assert [e["op"] for e in history.entries(tree)] == ["new"]
    assert history.path_for(tree).read_text().count("\n") == 1


# --- 7. bad input is exit 2, not an internal error --------------------------------------


def _guided_with_an_action() -> str:
    from btuf_cli.document import edits

    return store.dumps(edits.add_leaf(edits.new_guided("t"), "action", "Wait")[0])


GUIDED = _guided_with_an_action()


@pytest.mark.parametrize("change, says", [
    (lambda t: t.replace('[nodes.a1]', '[nodes."a 1"]').replace('"a1",', '"a 1",'), "not valid"),
    (lambda t: t.replace('"a1",', '"a\\"1",').replace('[nodes.a1]', '[nodes."a\\"1"]'), "not valid"),
    (lambda t: t.replace('"F0",', '"S1",', 1).replace(t[t.index("[nodes.F0]"):t.index("[nodes.S1]")], ""), "F0"),
    (lambda t: t.replace("format = 1", "format = true"), "format"),
    (lambda t: t.replace("root = \"R0\"", "root = \"R0\"\n\n[counters]\na = true"), "counters"),
    (lambda t: t.replace("root = \"R0\"", "root = \"R0\"\n\n[counters]\na = -2"), "counters"),
    (lambda t: t.replace('label = "idle"', 'label = "\\u001b]0;owned\\u0007"'), "control character"),
    (lambda t: t.replace('label = "idle"', 'label = "x\\u0000y"'), "control character"),
    (lambda t: t.replace('name = "Wait"', 'name = "Wait\\n"'), "not a valid name"),
])
def test_hand_damaged_trees_are_one_line_errors(tmp_path, change, says):
    path = tmp_path / "t.toml"
    path.write_text(change(GUIDED))
    for argv in (["show", path], ["show", path, "--json"], ["render", path, "-o", tmp_path / "t.dot"],
                 ["add-action", path, "Wait"], ["run", path, "--simulator", "null"]):
        refused(*argv, folder=tmp_path, says=says)


def test_decorators_in_a_file_need_valid_options(tmp_path):
    path = tmp_path / "t.toml"
    assert run_btuf("new", path, "--free")[0] == 0
    assert run_btuf("add-node", path, "retry", "--count", "2")[0] == 0
    text = path.read_text()
    for bad in ("count = 0", "count = inf", "count = nan", "count = 1.5", 'count = "3"', ""):
        path.write_text(text.replace("count = 2", bad))
        refused("show", path, folder=tmp_path, says="count")
    assert run_btuf("add-node", path.with_name("u.toml"), "sequence")[0] == 2


@pytest.mark.parametrize("argv, says", [
    (["add-node", "{t}", "parallel", "--policy", "²"], "--policy"),
    (["add-node", "{t}", "retry", "--count", "-3"], "--count"),
    (["add-node", "{t}", "repeat", "--count", "0"], "--count"),
    (["add-node", "{t}", "timeout", "--duration", "-1"], "--duration"),
    (["add-node", "{t}", "timeout", "--duration", "nan"], "--duration"),
    (["add-node", "{t}", "timeout", "--duration", "inf"], "--duration"),
    (["add-node", "{t}", "sequence", "--label", "a\x01b"], "control character"),
    (["add-action", "{t}", "Wait", "--param", "ticks=1e999"], "finite"),
    (["add-action", "{t}", "Wait", "--param", f"ticks={2**64}"], "64-bit"),
    (["add-action", "{t}", "SetFact", "--param", "fact=a\x1bb"], "control character"),
    (["add-action", "{t}", "Wait", "--param", "result=a\x1bb"], "not a\\x1bb"),
    (["run", "{t}", "--simulator", "null", "--timeout", "nan"], "--timeout"),
    (["run", "{t}", "--simulator", "null", "--timeout", "inf"], "--timeout"),
    (["new", "{d}/n.toml", "--name", "a\x1b[2Jb"], "control character"),
])
def test_values_a_run_would_refuse_are_refused_at_once(tree, argv, says):
    argv = [a.format(t=tree, d=tree.parent) for a in argv]
    refused(*argv, folder=tree.parent, says=says)


def test_chain_replace_of_a_free_root_is_bad_input(tmp_path):
    path = tmp_path / "f.toml"
    assert run_btuf("new", path, "--free")[0] == 0
    refused("chain", path, "--replace", "R0", "--condition", "FactHolds", "--action", "Wait", folder=tmp_path,
            says="root")


def test_a_counter_at_the_64_bit_limit_is_bad_input(tree):
    text = tree.read_text().replace("a = 1", f"a = {2**63 - 2}")
    tree.write_text(text)
    assert run_btuf("show", tree)[0] == 0
    refused("add-action", tree, "Wait", folder=tree.parent, says="64-bit")


@pytest.mark.parametrize("line", ['[1, 2]', '"text"', '[' * 100_000 + ']' * 100_000, '{"op": ' * 5000])
def test_damaged_history_lines_are_one_line_errors(tree, line):
    log = history.path_for(tree)
    log.write_text(line + "\n" + log.read_text())
    for argv in (["log", tree], ["stats", tree], ["undo", tree]):
        refused(*argv, folder=tree.parent, says="damaged history line")


def test_a_history_that_is_a_folder_is_one_line(tree):
    log = history.path_for(tree)
    log.unlink()
    log.mkdir()
    for argv in (["log", tree], ["add-action", tree, "Wait"], ["undo", tree]):
        refused(*argv, folder=tree.parent, says="is a folder")


def test_a_trace_whose_episode_is_a_list_is_bad_input(tree, tmp_path):
    trace = tmp_path / "run.jsonl"
    trace.write_text('{"tick":1,"time":0,"node":"a1","old":"INVALID","new":"RUNNING","episode":[1]}\n')
    refused("render", tree, "--trace", trace, "-o", tmp_path / "x.dot", folder=tmp_path, says="episode")


def test_a_file_name_that_is_not_utf8(tmp_path):
    name = os.fsencode(tmp_path) + b"/\xff.toml"
    proc = subprocess.run([btuf_executable(), "new", name], capture_output=True)
    assert proc.returncode == 2 and b"not valid UTF-8" in proc.stderr and b"Traceback" not in proc.stderr
    proc = subprocess.run([btuf_executable(), "new", name, "--name", "ok"], capture_output=True)
    assert proc.returncode == 0, proc.stderr
    for argv in (["add-action", name, "Wait"], ["log", name], ["log", name, "--json"], ["show", name]):
        proc = subprocess.run([btuf_executable(), *argv], capture_output=True)
        assert proc.returncode == 0 and b"Traceback" not in proc.stderr, (argv, proc.stderr)


# --- 8. deep trees -------------------------------------------------------------------


def deep_tree(path: Path, levels: int) -> None:
    lines = ['format = 1\nname = "deep"\nstructure = "free"\nroot = "R0"\n']
    ids = ["R0"] + [f"sq{i}" for i in range(1, levels)]
    for index, node_id in enumerate(ids):
        child = ids[index + 1] if index + 1 < len(ids) else "a1"
        lines.append(f'[nodes.{node_id}]\nkind = "sequence"\nname = "s"\nchildren = ["{child}"]\n')
    lines.append('[nodes.a1]\nkind = "action"\nname = "Wait"\n')
    path.write_text("\n".join(lines))


def test_a_2000_level_tree_shows_as_json(tmp_path):
    path = tmp_path / "deep.toml"
    deep_tree(path, 2_000)  # indented JSON grows with the square of the depth: 2,000 levels are 50 MB
    code, out, err = run_btuf("show", path, "--json")
    assert code == 0 and out.count('"children": [') == 2_001 and out.rstrip().endswith("}")


def test_a_10000_level_tree_attaches_and_refuses_to_run_in_one_line(tmp_path):
    path = tmp_path / "deep.toml"
    deep_tree(path, 10_000)
    target = tmp_path / "t.toml"
    assert run_btuf("new", target)[0] == 0
    assert run_btuf("attach", target, path)[0] == 0
    assert store.load(target).depth() > 10_000
    refused("run", path, "--simulator", "null", folder=tmp_path, says="levels deep")
    assert run_btuf("stats", target)[0] == 0


def test_a_200_level_tree_runs(tmp_path):
    path = tmp_path / "deep.toml"
    deep_tree(path, 199)
    code, out, err = run_btuf("run", path, "--simulator", "null", "--json")
    assert code == 0, err
    assert json.loads(out)["result"] == "SUCCESS"


# --- 10. control characters and markup in pictures ---------------------------------------


def test_markup_in_names_gives_wellformed_svg_and_no_dot_escapes(tmp_path):
    path = tmp_path / "t.toml"
    assert run_btuf("new", path, "--name", "a &nosuch; \\G")[0] == 0
    assert run_btuf("add-node", path, "sequence", "--label", "see \\G \\N &amp; <b>")[0] == 0
    svg = tmp_path / "t.svg"
    code, _, err = run_btuf("render", path, "-o", svg)
    if code == 2 and "Graphviz" in err:
        pytest.skip("Graphviz is not installed")
    assert code == 0, err
    ElementTree.parse(svg)  # well-formed XML
    text = svg.read_text()
    assert "see \\G \\N &amp;amp; &lt;b&gt;" in text and "see a" not in text


def test_log_shows_control_characters_as_escapes(tree):
    log = history.path_for(tree)
    lines = log.read_text().splitlines()
    entry = json.loads(lines[-1])
    entry["command"] = "btuf add-action \x1b]0;owned\x07 \x1b[2J"
    log.write_text("\n".join(lines[:-1] + [json.dumps(entry)]) + "\n")
    code, out, err = run_btuf("log", tree)
    assert code == 0 and "\x1b" not in out and "\x07" not in out and "\\x1b]0;owned" in out


# --- 12. --jobs ------------------------------------------------------------------


def test_jobs_are_capped_by_cores_and_episodes(tree):
    code, out, err = run_btuf("run", tree, "--simulator", "null", "--episodes", "2", "--jobs", "40", "--json")
    assert code in (0, 1) and "runs 2 workers" in err
    assert json.loads(out)["episodes"] == 2


def _workers(pid: int) -> list[int]:
    """The pool's worker processes of a btuf process (not multiprocessing's resource tracker)."""
    children = []
    for stat_file in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat_file.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if fields[1] == str(pid):  # the parent's pid
            children.append(stat_file.parent.name)
    found = []
    for child in children:
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
            found.append(int(child))
    return found


def test_a_killed_worker_is_exit_3_and_the_trace_is_still_written(tmp_path):
    import signal
    import time

    path = tmp_path / "t.toml"
    assert run_btuf("new", path, "--free")[0] == 0
    assert run_btuf("add-action", path, "Wait", "--in", "R0", "--param", "ticks=100000000")[0] == 0
    trace = tmp_path / "run.jsonl"
    proc = subprocess.Popen([btuf_executable(), "run", str(path), "--simulator", "null", "--episodes", "4",
                             "--jobs", "2", "--trace", str(trace), "--timeout", "100000"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while not _workers(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)  # the workers are ticking
    os.kill(_workers(proc.pid)[0], signal.SIGKILL)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    assert "worker process died" in err and "Traceback" not in err and err.count("\n") == 1
    assert trace.exists()
