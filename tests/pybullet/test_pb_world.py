"""Acceptance: the thesis's update loop across btuf invocations, in one PyBullet world file.

Every step is a real `btuf` command in a subprocess, as a shell or a Makefile runs it:
run, watch it fail, adapt, run again in the same world (``--world``).
"""

from __future__ import annotations

import base64
import json
import os
import signal
import subprocess
import time

import pytest

from btuf_cli.running import world as worlds
from btuf_testing import btuf_executable

pytestmark = pytest.mark.slow

PICK = ["FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper", "LiftObjectFromTableWithArm",
        "InspectObjectWhileLiftedFromTable", "PlaceObjectOnTable"]
HOME = [0.0, -0.38, 0.0, -1.466, 0.0, 1.087, 0.785]  # the scene's home pose: the arm at rest


def build(btuf, name, goal=True):
    btuf("new", name, check=0)
    if goal:
        btuf("add-condition", name, "ObjectPlacedOnTable", check=0)
    for skill in PICK:
        btuf("add-action", name, skill, check=0)


def shown(btuf, world, cwd=None):
    return json.loads(btuf("world", "show", world, "--json", check=0, cwd=cwd).stdout)


def close(a, b, tol):
    return max(abs(x - y) for x, y in zip(a, b)) <= tol


def thesis_loop(btuf, cwd):
    """Phase 2 fails on the obstacle, chain the fix, the next run continues and succeeds."""
    run = lambda *args, check: json.loads(btuf("run", *args, "--json", check=check, cwd=cwd).stdout)  # noqa: E731
    for args in (("new", "t.toml"), ("add-condition", "t.toml", "ObjectPlacedOnTable"),
                 *(("add-action", "t.toml", s) for s in PICK)):
        btuf(*args, check=0, cwd=cwd)
    failed = run("t.toml", "--scene", "pick_place_obstacle", "--world", "w.json", check=1)
    after_failure = shown(btuf, "w.json", cwd)
    (cwd / "copy.json").write_bytes((cwd / "w.json").read_bytes())  # the world as the failure left it
    btuf("chain", "t.toml", "--at", "1", "--condition", "ObstacleRemoved", "--action", "RemoveObstacleWithGripper",
         check=0, cwd=cwd)
    succeeded = run("t.toml", "--world", "w.json", check=0)
    return failed, after_failure, succeeded


def test_the_next_run_starts_where_the_failure_left_the_world_and_succeeds(btuf, tmp_path):
    (tmp_path / "a").mkdir()
    failed, after, succeeded = thesis_loop(btuf, tmp_path / "a")
    assert failed["failed_node"] == "a2" and "obstacle" in failed["reason"]
    assert after["runs"] == 1 and after["scene"] == "pick_place_obstacle"
    assert close(after["bodies"]["arm"]["joints"], HOME, 0.01)  # the reset Idler brought the arm back
    # One tick in a copy of that world: everything is where `world show` said (a fresh scene
    # would have the arm tucked under the table).
    btuf("run", "t.toml", "--world", "copy.json", "--max-ticks", "1", check=1, cwd=tmp_path / "a")
    one_tick = shown(btuf, "copy.json", tmp_path / "a")
    for body in ("object", "obstacle"):
        assert close(one_tick["bodies"][body]["position"], after["bodies"][body]["position"], 0.001), body
    assert close(one_tick["bodies"]["arm"]["joints"], after["bodies"]["arm"]["joints"], 0.01)
    assert succeeded["result"] == "SUCCESS"
    final = shown(btuf, "w.json", tmp_path / "a")
    assert final["runs"] == 2 and final["bodies"]["obstacle"]["moved"] > 0.2  # carried aside
    assert final["blackboard"]["/btuf_pybullet/object_placed"] is True

    # Determinism: the same commands in a fresh folder give the same world, byte for byte.
    (tmp_path / "b").mkdir()
    again = thesis_loop(btuf, tmp_path / "b")
    assert [again[0]["ticks"], again[2]["ticks"]] == [failed["ticks"], succeeded["ticks"]]
    assert (tmp_path / "a" / "w.json").read_bytes() == (tmp_path / "b" / "w.json").read_bytes()


def test_subtask_3_across_invocations(btuf, tmp_path):
    build(btuf, "s3.toml", goal=False)
    first = json.loads(btuf("run", "s3.toml", "--scene", "pick_place", "--world", "w.json", "--json",
                            "--trace", "one.jsonl", check=0).stdout)
    second = json.loads(btuf("run", "s3.toml", "--world", "w.json", "--json", "--trace", "two.jsonl",
                             check=0).stdout)
    started = {json.loads(line)["node"] for line in (tmp_path / "two.jsonl").read_text().splitlines()
               if json.loads(line)["new"] == "RUNNING"}
    assert {"a2", "a3", "a4", "a5", "a6"} <= started  # without a goal the second run redoes the work
    assert second["ticks"] > 300

    # A restored run is the second run of --repeat 2 in one process, exactly.
    repeat = json.loads(btuf("run", "s3.toml", "--scene", "pick_place", "--repeat", "2", "--world", "r.json",
                             "--json", check=0).stdout)
    assert [r["ticks"] for r in repeat["runs"]] == [first["ticks"], second["ticks"]]
    assert (tmp_path / "r.json").read_bytes() == (tmp_path / "w.json").read_bytes()

    # With the goal condition added in between, the next run succeeds at its first tick.
    btuf("run", "s3.toml", "--world", "fixed.json", "--scene", "pick_place", check=0)
    btuf("add-condition", "s3.toml", "ObjectPlacedOnTable", check=0)
    fixed = json.loads(btuf("run", "s3.toml", "--world", "fixed.json", "--json", "--trace", "fixed.jsonl",
                            check=0).stdout)
    lines = [json.loads(line) for line in (tmp_path / "fixed.jsonl").read_text().splitlines()]
    assert fixed["ticks"] == 1 and all(line["tick"] == 1 for line in lines)
    assert not any(line["node"].startswith("a") and line["new"] == "RUNNING" for line in lines)


def test_world_set_removes_the_obstacle_and_snapshot_shows_the_world(btuf, tmp_path):
    btuf("world", "new", "w.json", "--scene", "pick_place_obstacle", "--seed", "2", check=0)
    start = shown(btuf, "w.json")
    bad = btuf("world", "set", "w.json", "object.position=1,2", check=2)
    assert bad.stderr.count("\n") == 1 and "X,Y,Z" in bad.stderr
    btuf("world", "set", "w.json", "obstacle.remove", "object.position=0.5,0.05,0.65", check=0)
    changed = shown(btuf, "w.json")
    assert changed["bodies"]["obstacle"] == {"removed": True}
    assert close(changed["bodies"]["object"]["position"], [0.5, 0.05, 0.65], 1e-6)
    assert start["bodies"]["arm"] == changed["bodies"]["arm"]
    btuf("world", "snapshot", "w.json", "-o", "w.png", check=0)
    assert (tmp_path / "w.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The plain phase-2 tree now succeeds: nothing is in the way any more.
    build(btuf, "t.toml")
    assert json.loads(btuf("run", "t.toml", "--world", "w.json", "--json", check=0).stdout)["result"] == "SUCCESS"


def test_kill_9_during_run_world_leaves_the_old_or_the_new_world_file(btuf, tmp_path):
    build(btuf, "t.toml")
    btuf("world", "new", "w.json", "--scene", "pick_place", check=0)
    seen = set()
    for delay in (0.5, 1.2, 1.8, 2.4):
        before = (tmp_path / "w.json").read_bytes()
        proc = subprocess.Popen([btuf_executable(), "run", "t.toml", "--world", "w.json"], cwd=tmp_path,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        after = (tmp_path / "w.json").read_bytes()
        doc = worlds.decode(after.decode(), "w.json")  # never a broken file
        assert after == before or doc["runs"] == worlds.decode(before.decode(), "w")["runs"] + 1
        seen.add(after == before)
        assert base64.b64decode(doc["state"]["bullet"])[:6] == b"BULLET"
    btuf("world", "show", "w.json", check=0)
    btuf("run", "t.toml", "--world", "w.json", check=0)  # the next writer clears a killed one's leftovers
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".w.json.") and n.endswith(".tmp")]
    assert True in seen  # at least one kill came before the save
