"""End to end: `btuf run` with the btuf-pybullet plugin (headless PyBullet episodes; slow)."""

from __future__ import annotations

import json
import shlex

import pytest

from btuf_testing import btuf_ok, build_phase2

pytest.importorskip("btuf_pybullet")
pytest.importorskip("pybullet")

pytestmark = pytest.mark.slow

@pytest.fixture
def pick(tmp_path):
    """The phase-2 tree, built in this process: the runs below are the installed btuf's."""
    path = tmp_path / "pick.toml"
    build_phase2(btuf_ok, tmp_path, path)
    return path


def run_json(btuf, *args):
    proc = btuf("run", *args, "--json")
    return proc, json.loads(proc.stdout)


def test_pick_inspect_place_succeeds_and_the_tree_is_unchanged(btuf, pick, tmp_path):
    before = pick.read_bytes()
    trace = tmp_path / "trace.jsonl"
    proc, data = run_json(btuf, pick, "--trace", trace, "--snapshot", tmp_path / "pics")
    assert proc.returncode == 0, proc.stderr
    assert data["result"] == "SUCCESS" and data["simulator"] == "pybullet" and data["scene"] == "pick_place"
    assert data["ticks"] > 100 and data["sim_time"] > 5
    assert pick.read_bytes() == before
    finished = [json.loads(line) for line in trace.read_text().splitlines()]
    done = [line["node"] for line in finished if line["new"] == "SUCCESS" and line["node"].startswith("a")]
    assert done == ["a1", "a2", "a3", "a4", "a5"]
    # The goal holds once the cube is let go on the table: the goal check ends the place's retreat.
    place = [line["new"] for line in finished if line["node"] == "a6" and "check" not in line]
    assert place == ["RUNNING", "INVALID"]
    assert sorted(p.name for p in (tmp_path / "pics").iterdir()) == ["end.png", "start.png"]
    assert (tmp_path / "pics" / "start.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_obstacle_fails_with_a_suggestion_that_repairs_the_tree(btuf, pick):
    proc, data = run_json(btuf, pick, "--scene", "pick_place_obstacle")
    assert proc.returncode == 1
    assert data["failed_node"] == "a2" and "obstacle" in data["reason"]
    fix = f"btuf add-action {pick} RemoveObstacleWithGripper --at 1"
    assert fix in data["suggestions"]
    assert any(s.startswith(f"btuf chain {pick} --replace a2") for s in data["suggestions"])
    # The operator follows the suggestion; the repaired tree succeeds.
    btuf(*shlex.split(fix)[1:], check=0)
    proc, data = run_json(btuf, pick, "--scene", "pick_place_obstacle")
    assert proc.returncode == 0, data


def test_a_skill_before_its_requirement_fails_with_the_fix(btuf, tmp_path):
    path = tmp_path / "reach-first.toml"
    btuf("new", path, check=0)
    btuf("add-action", path, "ReachObjectWithArm", check=0)
    proc, data = run_json(btuf, path)
    assert proc.returncode == 1 and data["failed_node"] == "a1"
    assert f"btuf add-action {path} FreeArmFromUnderneathTable --at 0" in data["suggestions"]


def test_episodes_in_parallel_match_sequential(btuf, pick):
    _, one = run_json(btuf, pick, "--episodes", "3", "--seed", "5")
    _, two = run_json(btuf, pick, "--episodes", "3", "--seed", "5", "--jobs", "2")

    def strip(data):
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in data["runs"]]

    assert strip(one) == strip(two)
    assert one["episodes"] == 3 and [r["seed"] for r in one["runs"]] == [5, 6, 7]
    assert one["successes"] == two["successes"]


def test_repeat_in_the_same_world(btuf, pick):
    # The second run finds the object already placed: the goal check succeeds at once.
    proc, data = run_json(btuf, pick, "--repeat", "2")
    assert proc.returncode == 0, proc.stderr
    first, second = data["runs"]
    assert first["result"] == second["result"] == "SUCCESS"
    assert second["ticks"] < first["ticks"]


def test_a_run_that_draws_nothing_moves_exactly_as_one_that_draws(btuf, pick, tmp_path):
    """Without a window, snapshot or video the world loads no visual meshes (a faster start);
    the physics is the same to the last bit, and a run that draws shows the whole scene."""
    from btuf_pybullet.world import World

    from btuf_cli.plugins.registry import load_registry
    from btuf_cli.running.episodes import resolve_scene

    # 330 ticks: the arm freed, the cube reached, grasped and lifted, the inspection begun
    assert btuf("run", pick, "--world", "drawn.json", "--snapshot", "pics", "--max-ticks", "330").returncode == 1
    assert btuf("run", pick, "--world", "plain.json", "--max-ticks", "330").returncode == 1
    assert json.loads((tmp_path / "plain.json").read_text())["blackboard"]["/btuf_pybullet/LiftObjectFromTableWithArm"] == "SUCCESS"
    assert (tmp_path / "drawn.json").read_bytes() == (tmp_path / "plain.json").read_bytes()
    world = World()
    try:
        world.reset(resolve_scene(load_registry(), "pybullet", "pick_place")[1], 0)
        world.snapshot(str(tmp_path / "start.png"))
    finally:
        world.close()
    assert (tmp_path / "pics" / "start.png").read_bytes() == (tmp_path / "start.png").read_bytes()
