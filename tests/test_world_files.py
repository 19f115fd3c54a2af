"""World files as input from anyone: every field checked, only files this machine wrote
restored without a check in a child process, read-only files and dangling links refused,
and a run counted by the world file exactly when the tree's history records it."""

from __future__ import annotations

import json
import os
import stat

import pytest

from btuf_cli.document import history
from btuf_cli.running import world as worlds
from btuf_cli.running import world_check, world_key
from btuf_testing import run_btuf

NULL = ("--simulator", "null")


@pytest.fixture
def tree(tmp_path):
    path = tmp_path / "t.toml"
    for argv in (["new", path], ["add-action", path, "SetFact", "-p", "fact=done"]):
        assert run_btuf(*argv)[0] == 0
    return path


@pytest.fixture
def world(tmp_path, tree):
    """A null world file after one run, written (and marked) on this machine."""
    path = tmp_path / "w.json"
    assert run_btuf("run", tree, *NULL, "--world", path)[0] == 0
    return path


def forged(doc: dict, nan: bool = False, mark: bool = False) -> str:
    """A world file's text as someone else makes it: the plain checksum recomputed, no mark."""
    doc = {k: v for k, v in doc.items() if k not in ("checksum", "mark")}
    doc["checksum"] = worlds._checksum(doc)
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=nan) + "\n"
    return worlds.encode(doc) if mark else text


def refused(path, *argv, says: str) -> str:
    before = path.read_bytes()
    code, out, err = run_btuf(*argv)
    assert code == 2, (code, out, err)
    assert err.startswith("btuf: error: ") and err.count("\n") == 1, err
    assert says in err, err
    assert path.read_bytes() == before
    return err


def good(world) -> dict:
    return json.loads(world.read_text())


# --- every field ------------------------------------------------------------------------

BAD = {
    "format true": ({"btuf_world": True}, "world file format True"),
    "seed 1.5": ({"seed": 1.5}, "seed must be a whole number"),
    "seed a string": ({"seed": "0"}, "seed must be a whole number"),
    "seed true": ({"seed": True}, "seed must be a whole number"),
    "runs -1": ({"runs": -1}, "runs must be a count"),
    "time a string": ({"time": "0.5"}, "time must be a finite number"),
    "time NaN": ({"time": float("nan")}, "time must be a finite number"),
    "time Infinity": ({"time": float("inf")}, "time must be a finite number"),
    "steps Infinity": ({"state": {"steps": float("inf"), "facts": {}, "time": 0.0}}, "state['steps'] must be a finite"),
    "a NaN on the blackboard": ({"blackboard": {"/x": [1, float("nan")]}}, "blackboard['/x'][1] must be a finite"),
    "an unknown field": ({"extra": 1}, "unknown field 'extra'"),
    "scene a number": ({"scene": 3}, "scene must be"),
    "simulator empty": ({"simulator": ""}, "simulator must be"),
    "scene_sha256 short": ({"scene_sha256": "ab"}, "scene_sha256 must be"),
    "facts not booleans": ({"state": {"steps": 1, "facts": {"done": 1}, "time": 0.0}}, "state['facts']"),
    "a position of strings": ({"state": {"steps": 1, "facts": {}, "bodies": {"o": {"position": ["0", "0", "0"]}}}},
                              "state['bodies']['o']['position'] must be a list of finite numbers"),
    "a blackboard too deep": ({"blackboard": {"/x": json.loads("[" * 40 + "]" * 40)}}, "nested too deeply"),
}


@pytest.mark.parametrize("name", list(BAD))
def test_a_world_file_with_a_wrong_field_is_one_line_naming_it(world, tree, name):
    change, says = BAD[name]
    world.write_text(forged({**good(world), **change}, nan=True))
    refused(world, "world", "show", world, says=says)
    refused(world, "run", tree, "--world", world, says=says)
    assert str(world) in refused(world, "world", "set", world, "fact.done=true", says=says)


@pytest.mark.parametrize("depth", [980, 100_000])  # 980: parsed, but deeper than a checksum can encode
def test_deeply_nested_lists_are_one_line_naming_the_field(world, tree, depth):
    doc = good(world)
    doc["blackboard"] = {"/x": 0}
    text = forged(doc).replace('"blackboard":{"/x":0}', '"blackboard":{"/x":' + "[" * depth + "]" * depth + "}")
    world.write_text(text)
    refused(world, "world", "show", world, says="blackboard is nested too deeply")
    refused(world, "run", tree, "--world", world, says="blackboard is nested too deeply")


def test_the_null_world_checks_its_own_state(world, tree):
    doc = good(world)
    world.write_text(forged({**doc, "state": {**doc["state"], "steps": "3"}}))
    refused(world, "run", tree, "--world", world, says="the saved null world's steps must be a count")
    world.write_text(forged({**doc, "state": {**doc["state"], "gravity": 0}}))
    refused(world, "run", tree, "--world", world, says="unknown field 'gravity'")


# --- the mark: files this machine wrote, and all others -----------------------------------


@pytest.fixture
def children(monkeypatch):
    """Count the checks in a child process (and still make them)."""
    seen = []
    real = world_check.check

    def counted(doc, *args, **kwargs):
        seen.append(doc["runs"])
        return real(doc, *args, **kwargs)

    monkeypatch.setattr(world_check, "check", counted)
    return seen


def test_a_world_file_written_here_restores_without_a_child(world, tree, children):
    assert worlds.marked(worlds.decode(world.read_text(), "w"))
    assert run_btuf("run", tree, "--world", world)[0] == 0
    assert run_btuf("world", "set", world, "fact.x=true")[0] == 0
    assert children == []
    key = world_key._path()
    assert stat.S_IMODE(key.stat().st_mode) == 0o600 and key.stat().st_size == world_key.SIZE


def test_a_world_file_of_another_key_goes_through_the_child_and_is_marked_again(world, tree, children, monkeypatch,
                                                                                  tmp_path):
    monkeypatch.setenv("BTUF_CACHE_DIR", str(tmp_path / "another"))  # another person's btuf
    assert not worlds.marked(worlds.decode(world.read_text(), "w"))
    assert run_btuf("run", tree, "--world", world)[0] == 0
    assert children == [1]
    assert worlds.marked(worlds.decode(world.read_text(), "w"))  # btuf wrote it from its own world
    assert run_btuf("run", tree, "--world", world)[0] == 0
    assert children == [1]


def test_a_world_file_without_a_mark_goes_through_the_child(world, tree, children):
    world.write_text(forged(good(world)))
    assert run_btuf("run", tree, "--world", world)[0] == 0
    assert children == [1]


def test_a_key_others_can_read_is_not_trusted(world, tree, children):
    os.chmod(world_key._path(), 0o644)
    assert run_btuf("run", tree, "--world", world)[0] == 0
    assert children == [1]


@pytest.mark.parametrize("child, says", [
    ("import os, signal; os.kill(os.getpid(), signal.SIGSEGV)", "crashed a test process (SIGSEGV)"),
    ("import time; time.sleep(30)", "did not finish in 1 s"),
    ("import sys; print('btuf: error: the saved state is odd', file=sys.stderr); sys.exit(2)", "the saved state is odd"),
])
def test_a_child_that_crashes_hangs_or_fails_means_a_damaged_world_file(world, tree, monkeypatch, child, says):
    world.write_text(forged(good(world)))
    monkeypatch.setattr(world_check, "_CHILD", child)
    monkeypatch.setattr(world_check, "TIMEOUT", 1.0)
    err = refused(world, "run", tree, "--world", world, says=says)
    assert f"damaged world file {world}: " in err


def test_the_world_restored_is_the_one_the_child_saved_not_the_files(world, tree, monkeypatch):
    # A damaged state may crash native code in one process and not in another: btuf
    # restores the state the child's simulator saved from what it restored, never the file's.
    world.write_text(forged(good(world)))
    monkeypatch.setattr(world_check, "_CHILD", (
        "import json, sys\n"
        "job = json.loads(sys.stdin.read())\n"
        "json.dump({**job['state'], 'facts': {'saved_by_the_child': True}}, open(job['result'], 'w'))\n"))
    assert run_btuf("run", tree, "--world", world)[0] == 0
    assert worlds.decode(world.read_text(), "w")["state"]["facts"].get("saved_by_the_child") is True


def test_a_child_that_saves_no_world_means_a_damaged_world_file(world, tree, monkeypatch):
    world.write_text(forged(good(world)))
    monkeypatch.setattr(world_check, "_CHILD", "import sys; sys.stdin.read()")
    refused(world, "run", tree, "--world", world, says="the test process saved no world")


def test_the_child_is_isolated_and_starts_in_the_root_folder(world, tree, monkeypatch):
    monkeypatch.chdir(world.parent)
    (world.parent / "btuf_cli").mkdir()  # a planted package in the current folder is never imported
    (world.parent / "btuf_cli" / "__init__.py").write_text("raise SystemExit(7)\n")
    world.write_text(forged(good(world)))
    monkeypatch.setattr(world_check, "_CHILD", world_check._CHILD.replace(
        "sys.exit(", "assert sys.flags.isolated and os.getcwd() == '/' and '' not in sys.path; sys.exit(").replace(
        "import json, sys", "import json, os, sys"))
    assert run_btuf("run", tree, "--world", world)[0] == 0


# --- read-only files, dangling links --------------------------------------------------------


def test_a_read_only_world_file_is_not_replaced(world, tree):
    os.chmod(world, 0o444)
    entries = history.entries(tree)
    refused(world, "run", tree, "--world", world, says="is read-only")
    refused(world, "world", "set", world, "fact.x=true", says="is read-only")
    assert history.entries(tree) == entries
    assert stat.S_IMODE(world.stat().st_mode) == 0o444


def test_a_dangling_world_link_says_it_points_nowhere(tmp_path, tree):
    link = tmp_path / "link.json"
    link.symlink_to("gone.json")
    code, _, err = run_btuf("run", tree, *NULL, "--world", link)
    assert code == 2 and "which does not exist" in err and "btuf new" not in err, err
    assert link.is_symlink() and not (tmp_path / "gone.json").exists()
    assert run_btuf("world", "new", link, *NULL)[0] == 0  # made where the link points
    assert link.is_symlink() and worlds.decode((tmp_path / "gone.json").read_text(), "w")["runs"] == 0


# --- the world file and the tree's history count the same runs ------------------------------


def world_runs(tree) -> int:
    return sum(1 for e in history.entries(tree) if e.get("op") == "run" and "world" in e)


def test_a_world_file_put_back_keeps_the_run_its_history_records(world, tree):
    backup = world.read_bytes()
    assert run_btuf("run", tree, "--world", world)[0] == 0
    assert world_runs(tree) == 2
    world.write_bytes(backup)  # the operator goes back to the world before that run
    assert world_runs(tree) == 2
    assert run_btuf("run", tree, "--world", world)[0] == 0
    assert world_runs(tree) == 3 and good(world)["runs"] == 2


def test_a_run_that_died_before_its_world_was_installed_is_not_counted(world, tree, monkeypatch):
    from btuf_cli.document import store

    real = store.install

    def dies(tmp, path):
        if str(tmp).endswith(".pending"):
            raise KeyboardInterrupt  # stands for a kill: nothing after it is cleaned up
        return real(tmp, path)

    before = world.read_bytes()
    with monkeypatch.context() as patch:
        patch.setattr(store, "install", dies)
        patch.setattr(store, "discard", lambda tmp: None)
        patch.setattr(history, "take_back", lambda *a: None)
        assert run_btuf("run", tree, "--world", world)[0] == 130
    assert world.read_bytes() == before and world_runs(tree) == 1  # readers drop the entry at once
    assert [p.name for p in world.parent.iterdir() if p.name.endswith(".pending")]
    assert run_btuf("run", tree, "--world", world)[0] == 0  # the next writer settles it
    assert world_runs(tree) == 2 == good(world)["runs"]
    assert not [p.name for p in world.parent.iterdir() if p.name.endswith(".pending")]


def test_a_history_from_someone_else_removes_no_file_it_names(tmp_path, tree):
    """A run entry whose pending world is some other file: kept as a run, the file kept."""
    precious = tmp_path / "precious.txt"
    precious.write_text("mine\n")
    entry = {"time": "2026-01-01T00:00:00+0000", "op": "run",
             "world": {"file": str(tmp_path / "w.json"), "pending": str(precious)}}
    with open(history.path_for(tree), "a") as handle:
        handle.write(json.dumps(entry) + "\n")
    assert history.entries(tree)[-1]["op"] == "run"
    assert run_btuf("add-action", tree, "Wait")[0] == 0
    assert precious.read_text() == "mine\n"
