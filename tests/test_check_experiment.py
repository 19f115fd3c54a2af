"""The thesis's experiment, the trees built by trees/Makefile's own recipes (without their
PyBullet runs): `btuf check` finds phases 2 and 3 and the fixed subtasks clean (no error,
no warning) and names the intended fix of the thesis's Table 4.4 for each broken subtask;
each tree is rebuilt from its `btuf log` alone."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from btuf_testing import btuf_executable, replay_log

ROOT = Path(__file__).resolve().parent.parent
TREES = ["pick_inspect_place", "pick_inspect_place_obstacle", "subtask1", "subtask1_fixed", "subtask2",
         "subtask2_fixed", "subtask3", "subtask3_fixed"]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("trees")
    shutil.copy(ROOT / "trees" / "Makefile", folder / "Makefile")
    env = dict(os.environ, BTUF_CACHE_DIR=str(folder / "cache"))
    # -o: the phase-3 tree is a copy of phase 2 after its failed run; take that run as done.
    proc = subprocess.run(["make", "-j2", f"BTUF={btuf_executable()}", "-o", "pick_inspect_place.obstacle.trace.jsonl",
                           *(f"{t}.toml" for t in TREES)], cwd=folder, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return folder


def check(folder, tree, *args):
    proc = subprocess.run([btuf_executable(), "check", f"{tree}.toml", "--json", *args], cwd=folder,
                          capture_output=True, text=True, env=dict(os.environ, BTUF_CACHE_DIR=str(folder / "cache")))
    assert proc.returncode in (0, 1), proc.stderr
    return proc.returncode, json.loads(proc.stdout)


@pytest.mark.parametrize("tree", ["pick_inspect_place", "pick_inspect_place_obstacle", "subtask1_fixed",
                                  "subtask2_fixed", "subtask3_fixed"])
def test_working_trees_check_clean(folder, tree):
    code, report = check(folder, tree, "--strict")
    assert code == 0 and report["errors"] == report["warnings"] == 0, report["findings"]


def test_subtask1_the_missing_grasp(folder):
    code, report = check(folder, "subtask1")
    (error,) = [f for f in report["findings"] if f["severity"] == "error"]
    assert code == 1 and error["rule"] == "precondition" and error["node"] == "a3"
    assert error["fix"] == "btuf add-action subtask1.toml GraspObjectWithGripper --at 2"


def test_subtask2_the_superfluous_branch(folder):
    code, report = check(folder, "subtask2")
    (error,) = [f for f in report["findings"] if f["severity"] == "error"]
    assert code == 1 and error["rule"] == "branch-cannot-succeed" and error["node"] == "bc1"
    assert error["fix"] == "btuf remove subtask2.toml bc1"


def test_subtask3_the_missing_goal_condition(folder):
    code, report = check(folder, "subtask3")
    (warning,) = [f for f in report["findings"] if f["severity"] == "warning"]
    assert code == 0 and report["errors"] == 0 and warning["rule"] == "no-goal"
    assert warning["fix"] == "btuf add-condition subtask3.toml ObjectPlacedOnTable"
    assert check(folder, "subtask3", "--strict")[0] == 1


def test_phase2_relies_on_the_world_and_the_obstacle_scene_breaks_it(folder):
    """Phase 2 assumes no obstacle (a note proposing the phase-3 chain); checked against the
    obstacle scene, that assumption is an error."""
    _, report = check(folder, "pick_inspect_place")
    (note,) = report["findings"]
    assert note["rule"] == "assumption" and note["fix"] == (
        "btuf chain pick_inspect_place.toml --at 1 --condition ObstacleRemoved --action RemoveObstacleWithGripper")
    code, report = check(folder, "pick_inspect_place", "--scene", "pick_place_obstacle")
    assert code == 1 and [f["rule"] for f in report["findings"]] == ["precondition"]
    assert check(folder, "pick_inspect_place_obstacle", "--scene", "pick_place_obstacle")[1]["findings"] == []


@pytest.mark.parametrize("scene", [None, "pick_place", "pick_place_obstacle"])
@pytest.mark.parametrize("tree", ["pick_inspect_place_obstacle", "subtask1_fixed", "subtask2_fixed", "subtask3_fixed"])
def test_no_fix_removes_a_branch_of_a_working_tree_in_any_scene(folder, tree, scene):
    """The chained obstacle branch is the thesis's robustness: in the scene without an
    obstacle its condition always holds, which is a note that keeps it, never `btuf remove`."""
    _, report = check(folder, tree, *(("--scene", scene) if scene else ()))
    assert not [fix for f in report["findings"] for fix in f["fixes"] if fix.startswith("btuf remove")], report
    robust = tree in ("pick_inspect_place_obstacle", "subtask2_fixed")  # those with the obstacle branch
    if robust or scene != "pick_place_obstacle":
        assert report["errors"] == report["warnings"] == 0, report["findings"]
    if scene == "pick_place" and robust:
        (note,) = [f for f in report["findings"] if f["rule"] == "always-holds"]
        assert note["severity"] == "note" and "keeps the tree robust where a run starts without it" in note["why"]


def test_a_second_obstacle_removal_after_the_reach_undoes_nothing(folder):
    """RemoveObstacleWithGripper skips itself where the obstacle is gone already, so the
    one after the reach does not undo ObjectReachedWithArm: no violated-subgoal."""
    env = dict(os.environ, BTUF_CACHE_DIR=str(folder / "cache"))
    subprocess.run([btuf_executable(), "new", "twice.toml", "--from", "pick_inspect_place_obstacle.toml"],
                   cwd=folder, check=True, capture_output=True, env=env)
    subprocess.run([btuf_executable(), "add-action", "twice.toml", "RemoveObstacleWithGripper", "--at", "3"],
                   cwd=folder, check=True, capture_output=True, env=env)
    for scene in (None, "pick_place", "pick_place_obstacle"):
        code, report = check(folder, "twice", *(("--scene", scene) if scene else ()))
        assert code == 0 and report["errors"] == report["warnings"] == 0, report["findings"]


def test_the_experiments_trees_are_rebuilt_from_their_logs(folder, tmp_path):
    """Each tree from its `btuf log` alone in a fresh folder: the same bytes (the slow
    test_experiment.py does it after the runs)."""
    for name in TREES:
        fresh = tmp_path / f"fresh-{name}"
        fresh.mkdir()
        rebuilt = replay_log(folder / f"{name}.toml", fresh, sources=folder)
        assert rebuilt.read_bytes() == (folder / f"{name}.toml").read_bytes(), name
