"""Demonstrations recorded by key scripts in real headless PyBullet (slow): a reach shown at
seed 0 in place of ReachObjectWithArm, a push shown at seed 0 in place of
RemoveObstacleWithGripper. A few seeds here; 20 in the acceptance tests."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from btuf_cli.learning import demo
from btuf_testing import btuf_executable, build_phase2, teach_reaches

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent


def btuf(cwd, *args, check=0):
    env = dict(os.environ, BTUF_CACHE_DIR=str(cwd / ".cache"))
    env.pop("BTUF_SKILLS_PATH", None)
    proc = subprocess.run([btuf_executable(), *map(str, args)], cwd=cwd, capture_output=True, text=True, env=env)
    if check is not None:
        assert proc.returncode == check, (args, proc.stdout, proc.stderr)
    return proc


@pytest.fixture(scope="module")
def taught(tmp_path_factory):
    """The phase-2 tree with a reach taught from examples/reach.keys (frames object and world),
    and the phase-3 tree with a push taught from examples/push.keys."""
    d = tmp_path_factory.mktemp("taught")
    btuf(d, "demo", "record", "reach.jsonl", "--scene", "pick_place", "--seed", "0", "--keys", ROOT / "examples/reach.keys")
    btuf(d, "demo", "record", "push.jsonl", "--scene", "pick_place_obstacle", "--seed", "0",
         "--keys", ROOT / "examples/push.keys")
    build_phase2(btuf, d)
    teach_reaches(btuf, d, "reach.jsonl", {"object": "ReachTaught", "world": "ReachReplayed"})
    btuf(d, "teach", "PushObstacleAside", "push.jsonl", "--frame", "object", "--body", "obstacle",
         "--requires", "!ArmBlockedByTable", "--achieves", "ObstacleRemoved", "--violates", "ObjectReachedWithArm")
    btuf(d, "new", "push.toml", "--from", "p2.toml")
    btuf(d, "chain", "push.toml", "--at", "1", "--condition", "ObstacleRemoved", "--action", "PushObstacleAside")
    return d


def rate(d, tree, scene, seed, episodes):
    proc = btuf(d, "run", tree, "--scene", scene, "--seed", seed, "--episodes", episodes, "--jobs", "2", "--json",
                check=None)
    assert proc.returncode in (0, 1), proc.stderr
    data = json.loads(proc.stdout)
    return data["success_rate"] if "runs" in data else float(data["result"] == "SUCCESS")


def test_a_key_script_records_a_reach_that_ends_around_the_cube(taught):
    shown = demo.read(taught / "reach.jsonl")
    assert shown.header["source"].startswith("btuf demo record --keys") and shown.header["seed"] == 0
    assert 140 <= len(shown.samples) <= 160  # 5 s at 30 Hz: space at 0.2 s to space at 5.2 s
    cube = shown.bodies["object"]["position"]
    end = shown.samples[-1]
    assert abs(end.position[0] - cube[0]) < 0.01 and abs(end.position[1] - cube[1]) < 0.01
    assert abs(end.position[2] - cube[2]) < 0.01 and end.gripper > 0.07
    first = shown.samples[0]
    assert first.position[2] - end.position[2] > 0.18  # it came down from home, physically
    push = demo.read(taught / "push.jsonl")
    assert "obstacle" in push.bodies and min(s.gripper for s in push.samples) < 0.01  # the fingers closed


def test_the_taught_reach_and_push_work_on_other_seeds(taught):
    assert rate(taught, "object.toml", "pick_place", 1, 2) == 1.0
    assert rate(taught, "push.toml", "pick_place_obstacle", 1, 1) == 1.0


def test_a_session_that_records_nothing_writes_nothing(tmp_path):
    (tmp_path / "k.keys").write_text("0.5 w 1\n2 enter\n")
    proc = btuf(tmp_path, "demo", "record", "d.jsonl", "--keys", "k.keys", check=2)
    assert "nothing was recorded" in proc.stderr and proc.stderr.count("\n") == 1
    assert not (tmp_path / "d.jsonl").exists()


@pytest.mark.acceptance
def test_acceptance_a_reach_taught_from_a_key_script_generalises(taught):
    rates = {frame: rate(taught, f"{frame}.toml", "pick_place", 1, 20) for frame in ("object", "world")}
    print("success rates over seeds 1-20:", rates)
    assert rates["object"] >= 0.9, rates
    assert rates["world"] <= rates["object"] - 0.3, rates


@pytest.mark.acceptance
def test_acceptance_a_push_taught_from_a_key_script_clears_the_obstacle(taught):
    found = rate(taught, "push.toml", "pick_place_obstacle", 1, 20)
    print("push success rate over seeds 1-20:", found)
    assert found >= 0.8
