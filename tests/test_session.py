"""`btuf session TREE`: lines become btuf's one-shot commands; edits go through the tree's history."""

from __future__ import annotations

import json
import subprocess

import pytest

from btuf_cli.running import world as worlds
from btuf_cli.commands.session import argv_for
from btuf_cli.errors import BtufError
from btuf_testing import btuf_executable

PICK = ["FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper", "LiftObjectFromTableWithArm",
        "InspectObjectWhileLiftedFromTable", "PlaceObjectOnTable"]


def test_a_line_is_the_one_shot_command_without_btuf_tree():
    start = ["--scene", "s"]
    assert argv_for("add-action Wait -p ticks=2", "t.toml", "w.json", True, start) == [
        "add-action", "t.toml", "Wait", "-p", "ticks=2"]
    assert argv_for("chain --at 1 --condition 'A B' --action X", "t.toml", "w", True, start)[:6] == [
        "chain", "t.toml", "--at", "1", "--condition", "A B"]
    assert argv_for("run --max-ticks 3", "t.toml", "w.json", True, start) == [
        "run", "t.toml", "--world", "w.json", "--scene", "s", "--max-ticks", "3"]
    assert argv_for("run", "t.toml", "w.json", False, start) == ["run", "t.toml", "--world", "w.json"]
    assert argv_for("world show --json", "t.toml", "w.json", False, start) == ["world", "show", "w.json", "--json"]
    assert argv_for("   ", "t.toml", "w.json", False, start) is None
    for bad in ("new x.toml", "world delete", "run 'unclosed", "frobnicate"):
        with pytest.raises(BtufError):
            argv_for(bad, "t.toml", "w.json", False, start)


NULL_SCRIPT = [
    "add-condition FactHolds -p fact=done",
    "add-action Wait -p ticks=2 -p result=FAILURE",
    "run",  # fails: the action fails
    "world set fact.other=true",  # the operator changes the world between runs
    "remove a1",
    "add-action SetFact -p fact=done",
    "run",  # succeeds, in the same world
    "not-a-command",
    "world show --json",
]
ONE_SHOT = [["new", "t.toml"], ["add-condition", "t.toml", "FactHolds", "-p", "fact=done"],
            ["add-action", "t.toml", "Wait", "-p", "ticks=2", "-p", "result=FAILURE"], ["remove", "t.toml", "a1"],
            ["add-action", "t.toml", "SetFact", "-p", "fact=done"]]


def _stats(folder):
    proc = subprocess.run([btuf_executable(), "stats", "t.toml", "--json"], cwd=folder, capture_output=True,
                          text=True, check=True)
    return json.loads(proc.stdout)


def test_a_piped_session_edits_like_one_shot_commands_and_keeps_its_world(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    subprocess.run([btuf_executable(), "new", "t.toml"], cwd=tmp_path / "a", check=True)
    proc = subprocess.run([btuf_executable(), "session", "t.toml", "--simulator", "null", "--world", "w.json"],
                          cwd=tmp_path / "a", input="\n".join(NULL_SCRIPT) + "\n", capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr  # the worst line: not-a-command (a failed run alone would be 1)
    assert proc.stderr.index("FAILURE") < proc.stderr.index("SUCCESS")
    assert "unknown command 'not-a-command'" in proc.stderr
    shown = json.loads(proc.stdout.strip().splitlines()[-1])
    assert shown["runs"] == 2 and shown["facts"] == {"done": True, "other": True}
    assert worlds.decode((tmp_path / "a" / "w.json").read_text(), "w")["runs"] == 2

    for args in ONE_SHOT:
        subprocess.run([btuf_executable(), *args], cwd=tmp_path / "b", check=True, capture_output=True)
    assert (tmp_path / "a" / "t.toml").read_bytes() == (tmp_path / "b" / "t.toml").read_bytes()
    session, one_shot = _stats(tmp_path / "a"), _stats(tmp_path / "b")
    assert session["rc"] == 2 and one_shot["rc"] == 0  # the session's runs are counted
    assert session["ac"] == one_shot["ac"] > 0  # and its edits like one-shot ones


@pytest.mark.slow
def test_a_session_at_a_terminal_performs_the_thesis_loop(tmp_path):
    pexpect = pytest.importorskip("pexpect")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    subprocess.run([btuf_executable(), "new", "t.toml"], cwd=tmp_path / "a", check=True)
    child = pexpect.spawn(btuf_executable(), ["session", "t.toml", "--scene", "pick_place_obstacle"],
                          cwd=str(tmp_path / "a"), encoding="utf-8", timeout=60, dimensions=(50, 250))
    try:
        child.expect_exact("btuf> ")
        child.send("add-cond\tObjectPlaced\t\r")  # Tab completes commands and condition names
        child.expect_exact("c1")
        for i, skill in enumerate(PICK, 1):
            child.expect_exact("btuf> ")
            child.sendline(f"add-action {skill}")
            child.expect_exact(f"a{i}")
        child.expect_exact("btuf> ")
        child.sendline("run")
        child.expect_exact("FAILURE")
        child.expect_exact("btuf: exit 1")
        child.expect_exact("btuf> ")
        child.sendline("chain --at 1 --condition ObstacleRemoved --action RemoveObstacleWithGripper")
        child.expect_exact("bc1")
        child.expect_exact("btuf> ")
        child.sendline("run")
        child.expect_exact("SUCCESS")
        child.expect_exact("btuf> ")
        child.sendline("quit")
        child.expect(pexpect.EOF)
    finally:
        child.close(force=True)
    assert child.exitstatus == 0
    one_shot = [["new", "t.toml"], ["add-condition", "t.toml", "ObjectPlacedOnTable"],
                *(["add-action", "t.toml", s] for s in PICK),
                ["chain", "t.toml", "--at", "1", "--condition", "ObstacleRemoved", "--action",
                 "RemoveObstacleWithGripper"]]
    for args in one_shot:
        subprocess.run([btuf_executable(), *args], cwd=tmp_path / "b", check=True, capture_output=True)
    assert (tmp_path / "a" / "t.toml").read_bytes() == (tmp_path / "b" / "t.toml").read_bytes()
