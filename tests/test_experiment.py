"""The thesis's experiment (handout, Task 1 phases 2-3 and Task 2) reproduced by trees/Makefile
in real headless PyBullet, checked through the files and reports it leaves behind."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from btuf_testing import PICK_INSPECT_PLACE, btuf_executable, episode_counts

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Run `make -j2` on a copy of trees/Makefile, as `make demo` does."""
    folder = tmp_path_factory.mktemp("trees")
    shutil.copy(ROOT / "trees" / "Makefile", folder / "Makefile")
    env = dict(os.environ, BTUF_CACHE_DIR=str(folder / "cache"))
    proc = subprocess.run(["make", "-j2", f"BTUF={btuf_executable()}"], cwd=folder, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return folder


def report(folder: Path, name: str) -> dict:
    return json.loads((folder / f"{name}.run.json").read_text())


def btuf(folder, *args):
    proc = subprocess.run([btuf_executable(), *args], cwd=folder, capture_output=True, text=True)
    return proc


def stats(folder, tree) -> dict:
    return json.loads(btuf(folder, "stats", tree, "--json").stdout)


def trace(folder, name) -> list[dict]:
    return [json.loads(line) for line in (folder / f"{name}.trace.jsonl").read_text().splitlines()]


def leaf_names(folder, tree) -> dict:
    data = json.loads(btuf(folder, "show", tree, "--json").stdout)
    names = {}

    def walk(node):
        if node["kind"] in ("action", "condition"):
            names[node["id"]] = node["name"]
        for child in node["children"]:
            walk(child)

    walk(data["root"])
    return names


def test_phase2_tree_built_in_at_most_10_edits_succeeds(built):
    assert stats(built, "pick_inspect_place.toml")["ac"] <= 10
    run = report(built, "pick_inspect_place")
    assert run["result"] == "SUCCESS" and run["failed_node"] is None
    assert run["goal"] == {"c1": True} and run["goal_met"] is True and run["broken_promises"] == []
    assert run["world"]["object"]["on_table"]
    check = trace(built, "pick_inspect_place")[-1]  # the final goal check ends the trace
    assert (check["node"], check["new"], check["check"], check["tick"]) == ("c1", "SUCCESS", "goal", run["ticks"])
    for picture in ("pick_inspect_place.png", "pick_inspect_place.trace.png", "snapshots/pick_inspect_place/end.png"):
        assert (built / picture).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_phase2_tree_with_only_free_arm_succeeds_but_says_its_goal_does_not_hold(tmp_path):
    """The actions are trusted to achieve the goal (F0 succeeds with them); btuf checks it."""
    for args in (("new", "t.toml"), ("add-condition", "t.toml", "ObjectPlacedOnTable"),
                 ("add-action", "t.toml", "FreeArmFromUnderneathTable")):
        assert btuf(tmp_path, *args).returncode == 0
    proc = btuf(tmp_path, "run", "t.toml", "--scene", "pick_place", "--require-goal", "--json")
    data = json.loads(proc.stdout)
    assert data["result"] == "SUCCESS" and data["goal"] == {"c1": False} and data["goal_met"] is False
    assert proc.returncode == 1, proc.stderr  # --require-goal: the job was not done
    assert "SUCCESS, but the goal ObjectPlacedOnTable? does not hold" in proc.stderr
    assert data["failed_node"] == "c1"
    assert data["suggestions"] == ["btuf add-action t.toml PlaceObjectFurtherAwayOnTable",
                                   "btuf add-action t.toml PlaceObjectOnTable"]
    assert data["broken_promises"] == []  # FreeArm did what it declares (!ArmBlockedByTable)


@pytest.mark.parametrize("episodes", episode_counts())
def test_phase2_tree_over_randomized_episodes_every_goal_holds(built, episodes):
    proc = btuf(built, "run", "pick_inspect_place.toml", "--scene", "pick_place", "--episodes", str(episodes),
                "--seed", "100", "--jobs", "2", "--json", "--require-goal")
    data = json.loads(proc.stdout)
    assert proc.returncode == 0 and data["episodes"] == episodes, proc.stderr
    assert data["goal_rate"] == data["success_rate"] == 1.0, [(r["seed"], r["reason"]) for r in data["runs"]]
    assert data["broken_promises"] == []


def test_phase2_tree_fails_safely_with_the_obstacle(built):
    run = report(built, "pick_inspect_place.obstacle")
    assert run["result"] == "FAILURE"
    names = leaf_names(built, "pick_inspect_place.toml")
    assert names[run["failed_node"]] == "ReachObjectWithArm"
    assert "obstacle" in run["reason"]
    assert run["world"]["obstacle"]["moved"] < 0.01 and run["world"]["obstacle"]["on_table"]
    # The robot asks for help: its first proposal is the phase-3 adaptation itself.
    assert run["suggestions"][0] == (
        "btuf chain pick_inspect_place.toml --at 1 --condition ObstacleRemoved --action RemoveObstacleWithGripper"
    )


def test_phase3_two_edits_and_success_on_both_scenes(built):
    assert stats(built, "pick_inspect_place_obstacle.toml")["ac"] == 2  # the copy and one chain
    log = btuf(built, "log", "pick_inspect_place_obstacle.toml", "--json").stdout.splitlines()
    assert [json.loads(line)["op"] for line in log][:2] == ["new", "edit"]
    assert report(built, "pick_inspect_place_obstacle")["result"] == "SUCCESS"
    assert report(built, "pick_inspect_place_obstacle.clear")["result"] == "SUCCESS"


@pytest.mark.parametrize("episodes", episode_counts())
@pytest.mark.parametrize("scene", ["pick_place", "pick_place_obstacle"])
def test_phase3_tree_over_randomized_episodes(built, scene, episodes):
    proc = btuf(built, "run", "pick_inspect_place_obstacle.toml", "--scene", scene, "--episodes", str(episodes),
                "--seed", "100", "--jobs", "2", "--json")
    data = json.loads(proc.stdout)
    assert data["episodes"] == episodes and len(data["runs"]) == episodes
    assert data["success_rate"] >= 0.95, [(r["seed"], r["reason"]) for r in data["runs"] if r["result"] != "SUCCESS"]
    # Every success did the job: the goal and the chained ObstacleRemoved? hold after it.
    assert data["goals"] == data["successes"], [(r["seed"], r["reason"]) for r in data["runs"]]
    assert all(r["goal"] == {"c1": True, "c2": True} for r in data["runs"] if r["result"] == "SUCCESS")
    assert data["broken_promises"] == []


def test_subtask1_missing_action_fixed_by_one_insert(built):
    broken = report(built, "subtask1")
    assert broken["result"] == "FAILURE"
    assert leaf_names(built, "subtask1.toml")[broken["failed_node"]] == "LiftObjectFromTableWithArm"
    assert stats(built, "subtask1_fixed.toml")["ac"] == 2  # the copy and one add-action --at
    assert report(built, "subtask1_fixed")["result"] == "SUCCESS"


def test_subtask2_superfluous_branch_fixed_by_one_remove(built):
    broken = report(built, "subtask2")
    assert broken["result"] == "FAILURE"
    assert leaf_names(built, "subtask2.toml")[broken["failed_node"]] == "GraspObjectWithGripper"
    assert broken["world"]["obstacle"]["moved"] < 0.01  # it never got to remove the obstacle
    assert stats(built, "subtask2_fixed.toml")["ac"] == 2
    fixed = report(built, "subtask2_fixed")
    assert fixed["result"] == "SUCCESS" and fixed["world"]["obstacle"]["moved"] > 0.1


def test_subtask3_goal_condition_stops_the_pipeline_from_repeating(built):
    names = leaf_names(built, "subtask3.toml")
    broken = trace(built, "subtask3")
    for run in (0, 1):  # without the goal condition, every action is ticked in both runs
        ticked = {names[line["node"]] for line in broken if line.get("run") == run and line["node"] in names}
        assert set(PICK_INSPECT_PLACE) <= ticked, (run, ticked)
    assert report(built, "subtask3")["result"] == "SUCCESS"

    assert stats(built, "subtask3_fixed.toml")["ac"] == 2
    fixed_names = leaf_names(built, "subtask3_fixed.toml")
    fixed = trace(built, "subtask3_fixed")
    second = [line for line in fixed if line.get("run") == 1]
    assert {line["tick"] for line in second} == {1}  # succeeds at its first tick
    assert not {fixed_names.get(line["node"]) for line in second} & set(PICK_INSPECT_PLACE)
    data = report(built, "subtask3_fixed")
    assert data["result"] == "SUCCESS" and data["runs"][1]["ticks"] == 1


#: Each tree `make demo` builds, with the traces its runs leave (trees/Makefile).
DEMO_TRACES = {
    "pick_inspect_place": ["pick_inspect_place", "pick_inspect_place.obstacle"],
    "pick_inspect_place_obstacle": ["pick_inspect_place_obstacle", "pick_inspect_place_obstacle.clear"],
    "subtask1": ["subtask1"], "subtask1_fixed": ["subtask1_fixed"],
    "subtask2": ["subtask2"], "subtask2_fixed": ["subtask2_fixed"],
    "subtask3": ["subtask3"], "subtask3_fixed": ["subtask3_fixed"],
}


@pytest.mark.parametrize("name", DEMO_TRACES)
def test_every_demo_tree_runs_in_bt_cpp_as_in_btuf(built, name):
    """The semantic round trip of a BT.CPP export: each demo tree, exported, loads in
    BehaviorTree.CPP itself with every leaf registered from the file's own TreeNodesModel, and
    ticked with leaves that replay its PyBullet run's statuses, ticks the same leaves in the
    same order to the same root result; the export also imports back to the same file."""
    pytest.importorskip("behaviortreepy")
    from btcpp_replay import Script, btcpp_replay, btuf_replay, runs

    from btuf_cli.document import store
    from btuf_cli.plugins.registry import registry_cached

    tree = store.load(built / f"{name}.toml")
    registry = registry_cached()
    assert btuf(built, "export", f"{name}.toml", "-o", f"{name}.xml", "--check").returncode == 0
    back = btuf(built, "import", f"{name}.xml", "-o", f"{name}.back.toml", "--name", tree.name)
    assert back.returncode == 0 and (built / f"{name}.back.toml").read_text() == (built / f"{name}.toml").read_text()
    for trace_name in DEMO_TRACES[name]:
        results = [report(built, trace_name)] if "runs" not in report(built, trace_name) else \
            report(built, trace_name)["runs"]
        for run, lines in zip(results, runs(trace(built, trace_name))):
            lines = [line for line in lines if not line.get("check")]  # the final goal check is not a tick
            script = Script(lines).status
            ticks = max(line["tick"] for line in lines) + 2
            ours = btuf_replay(tree, script, ticks)
            change = (lambda line: (line["tick"], line["node"], line["old"], line["new"]))
            assert [change(line) for line in ours.trace] == [change(line) for line in lines]  # a faithful replay
            theirs = btcpp_replay(tree, script, ticks, registry=registry)
            assert ours.result == theirs.result == run["result"], trace_name
            assert theirs.leaf_ticks == ours.leaf_ticks, trace_name


@pytest.mark.parametrize("name", list(DEMO_TRACES))
def test_every_demo_tree_is_rebuilt_from_its_log(built, name, tmp_path):
    """`btuf log` lines replay exactly: pasted into a fresh folder they build the same bytes."""
    from btuf_testing import replay_log

    rebuilt = replay_log(built / f"{name}.toml", tmp_path, sources=built)
    assert rebuilt.read_bytes() == (built / f"{name}.toml").read_bytes()
