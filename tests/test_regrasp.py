"""A cube knocked or slipping out of the gripper during the lift: the plain pick-inspect-place
sequence fails, the backward-chained tree with a reactive ObjectGraspedWithGripper? branch
(examples/regrasp.sh) grasps it again. Real PyBullet: the knock is an impulse, the slip a
grip that slackens; nothing fakes a condition's answer."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from btuf_testing import btuf_executable

ROOT = Path(__file__).resolve().parent.parent
KNOCK = "object.impulse=0,0,-1.2@LiftObjectFromTableWithArm+0.3"
SLIP = "object.slip=0.5@LiftObjectFromTableWithArm+0.5"
PLAIN, REGRASP = "pick_inspect_place.toml", "pick_inspect_place_regrasp.toml"


def test_slip_takes_a_positive_duration():
    from btuf_pybullet.scene import _Invalid, parse_disturbance

    slip = parse_disturbance("object.slip=0.5@LiftObjectFromTableWithArm+0.3")
    assert (slip.values, slip.action, slip.delay) == ([0.5], "LiftObjectFromTableWithArm", 0.3)
    for bad in ("object.slip=0@2", "object.slip@2", "object.slip=1,2@2"):
        with pytest.raises(_Invalid):
            parse_disturbance(bad)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    path = tmp_path_factory.mktemp("regrasp")
    env = {**os.environ, "BTUF": btuf_executable()}
    subprocess.run(["sh", str(ROOT / "examples" / "regrasp.sh"), str(path)], check=True, env=env)
    return path


def run(folder, tree, disturb, seed=0):
    proc = subprocess.run([btuf_executable(), "run", tree, "--scene", "pick_place", "--seed", str(seed), "--json",
                           "--disturb", disturb, "--trace", f"{tree}.trace.jsonl"],
                          cwd=folder, capture_output=True, text=True)
    trace = [json.loads(line) for line in (folder / f"{tree}.trace.jsonl").read_text().splitlines()]
    return proc.returncode, json.loads(proc.stdout), trace


def successes(trace, node):
    return sum(1 for e in trace if e["node"] == node and e["new"] == "SUCCESS" and "check" not in e)


@pytest.mark.slow
@pytest.mark.parametrize("disturb", [KNOCK, SLIP], ids=["knock", "slip"])
def test_the_plain_tree_fails_and_the_chained_one_grasps_again(folder, disturb):
    code, plain, _ = run(folder, PLAIN, disturb)
    assert code == 1 and "not held" in plain["reason"], plain["reason"]
    assert plain["world"]["disturbances"][0]["what"] == disturb
    code, chained, trace = run(folder, REGRASP, disturb)
    assert code == 0, chained["reason"]
    # reached twice, and ObjectGraspedWithGripper? held twice (it pre-empts the grasp once the fingers press)
    assert successes(trace, "a9") == 2 and successes(trace, "c3") == 2
    # the lift stopped with the cube gone, then ran again until ObjectLiftedFromTable? held
    lifts = [e["tick"] for e in trace if e["node"] == "a11" and e["new"] == "RUNNING"]
    lifted = [e["tick"] for e in trace if e["node"] == "c4" and e["new"] == "SUCCESS"]
    assert len(lifts) >= 2 and lifted and lifted[-1] > lifts[-1]
    assert chained["world"]["object"]["on_table"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [5, 14], ids=["rocking", "leaning"])
def test_a_knocked_cube_that_rocks_or_leans_on_the_hand_is_grasped_again(folder, seed):
    """Seed 5: the cube lands on an edge and topples back, its centre hardly moving; a reach
    aimed at it then came down 3.1 cm short. Seed 14: it comes to rest leaning on the open
    fingers, and falls flat only when the hand moves away. The second reach waits until the
    cube has lain still, neither moving nor turning, and backs the hand off a cube that
    leans on it."""
    code, chained, trace = run(folder, REGRASP, KNOCK, seed)
    assert code == 0, chained["reason"]
    assert successes(trace, "a9") == 2 and chained["world"]["object"]["on_table"]


def test_every_action_of_the_reactive_lists_but_the_last_is_guarded(folder):
    """btuf check finds no reactive restart: while the inspection runs, the list re-checks
    Lifted? and does not start the lift again while it holds."""
    proc = subprocess.run([btuf_executable(), "check", REGRASP, "--strict", "--json"], cwd=folder,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["warnings"] == 0


@pytest.mark.slow
def test_far_out_on_the_table_the_inspection_is_not_pre_empted_by_the_lift(folder):
    """12.5 cm further out the arm cannot lift the cube the lift's full 15 cm. With an
    unguarded lift in the reactive list, the list started the lift again at every tick of
    the inspection, and the episode ran into its 600 s timeout; guarded by Lifted?, the
    lift runs once, until the cube is lifted, and the inspection runs once, until the world
    measures the cube inspected (Inspected? then holds and ends it)."""
    proc = subprocess.run([btuf_executable(), "run", REGRASP, "--scene", "pick_place", "--json",
                           "--vary", "object.position.x=0.125", "--trace", "far.trace.jsonl"],
                          cwd=folder, capture_output=True, text=True)
    result = json.loads(proc.stdout)
    assert proc.returncode == 0 and result["result"] == "SUCCESS", result["reason"]
    trace = [json.loads(line) for line in (folder / "far.trace.jsonl").read_text().splitlines()]
    assert [e["new"] for e in trace if e["node"] == "a11"] == ["RUNNING", "INVALID"]  # one lift, until
    assert [e["new"] for e in trace if e["node"] == "c4" and "check" not in e] == ["FAILURE", "SUCCESS"]  # lifted
    assert [e["new"] for e in trace if e["node"] == "a8" and "check" not in e] == ["RUNNING", "INVALID"]
    assert [e["new"] for e in trace if e["node"] == "c2" and "check" not in e][-1] == "SUCCESS"


@pytest.mark.slow
def test_far_out_the_idler_ends_its_retreat_before_the_stretched_arm_nears_the_table(folder):
    """13 cm further out, the arm is stretched after the place, and raising the hand there
    lowers link 2 towards the table's edge: the guard stopped the Idler 0.6 cm from it. The
    retreat now ends once the hand is 2 cm up and an arm link is within 2 cm of the table;
    the joint move home lifts the links again, and the placed cube stays where it was put."""
    proc = subprocess.run([btuf_executable(), "run", REGRASP, "--scene", "pick_place", "--seed", "13", "--json",
                           "--vary", "object.position.x=0.131811", "--trace", "idler.trace.jsonl"],
                          cwd=folder, capture_output=True, text=True)
    result = json.loads(proc.stdout)
    assert proc.returncode == 0 and result["goal_met"], result["reason"]
    trace = [json.loads(line) for line in (folder / "idler.trace.jsonl").read_text().splitlines()]
    assert [e["new"] for e in trace if e["node"] == "I1"] == ["RUNNING", "SUCCESS"]
    assert result["world"]["object"]["on_table"] and result["world"]["object"]["position"][0] > 0.59


@pytest.mark.slow
@pytest.mark.acceptance
@pytest.mark.parametrize("disturb", [KNOCK, SLIP], ids=["knock", "slip"])
def test_acceptance_over_20_episodes(folder, disturb):
    name = "knock" if "impulse" in disturb else "slip"
    proc = subprocess.run([btuf_executable(), "sweep", PLAIN, REGRASP, "--scene", "pick_place", "--episodes", "20",
                           "--disturb", disturb, "--jobs", "2", "-o", f"{name}.json"],
                          cwd=folder, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    plain, chained = json.loads((folder / f"{name}.json").read_text())["summary"]
    assert plain["successes"] <= 2, plain  # the cube left the fingers: no grasp condition, no recovery
    assert chained["successes"] >= 16, chained  # >= 80 %: grasped again
