"""`btuf learn` from demonstrations recorded in real headless PyBullet from key scripts
(seeded): the learned trees are checked, counted and run. `make test` runs a few seeds;
`make acceptance` the issue's twenty."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from btuf_testing import btuf_subprocess

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parent.parent
KEYS = REPO / "examples"


btuf = btuf_subprocess


def _episodes(cwd, tree, seeds: int, *options) -> dict:
    proc = btuf(cwd, "run", tree, "--seed", "1", "--episodes", str(seeds), "--jobs", "2", "--json", *options,
                check=None)
    assert proc.returncode in (0, 1), proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def shown(tmp_path_factory):
    """pick → inspect → place shown at seed 0 of pick_place, and the tree learned from it."""
    folder = tmp_path_factory.mktemp("learn")
    btuf(folder, "demo", "record", "pip.jsonl", "--scene", "pick_place", "--seed", "0",
         "--keys", KEYS / "pick_inspect_place.keys")
    btuf(folder, "learn", "pip.toml", "pip.jsonl")
    return folder


def test_the_tree_learned_from_one_demonstration_is_checked_and_small(shown):
    proc = btuf(shown, "check", "pip.toml", "--scene", "pick_place", "--json")
    assert json.loads(proc.stdout)["errors"] == 0
    stats = json.loads(btuf(shown, "stats", "pip.toml", "--json").stdout)
    assert stats["tbtn"] <= 13.8 and stats["ac"] == 1  # the thesis's phase-2 trees: 13.8 nodes on average


def test_the_learned_tree_does_the_task_on_other_seeds(shown):
    summary = _episodes(shown, "pip.toml", 3, "--scene", "pick_place")
    assert summary["goals"] == 3, summary


@pytest.mark.acceptance
def test_the_learned_tree_does_the_task_in_95_percent_of_20_seeds(shown):
    summary = _episodes(shown, "pip.toml", 20, "--scene", "pick_place")
    assert summary["goals"] >= 19, summary


def test_learning_again_gives_the_same_bytes(shown):
    btuf(shown, "learn", "again.toml", "pip.jsonl", "--name", "pip")
    assert (shown / "again.toml").read_bytes() == (shown / "pip.toml").read_bytes()


@pytest.fixture(scope="module")
def obstacle(tmp_path_factory):
    """pick_place_obstacle at seed 0: the task shown without the obstacle, and with it pushed aside first."""
    folder = tmp_path_factory.mktemp("obstacle")
    where = ("--scene", "pick_place_obstacle", "--seed", "0")
    btuf(folder, "demo", "record", "plain.jsonl", *where, "--vary", "obstacle.probability=0",
         "--keys", KEYS / "pick_inspect_place.keys")
    btuf(folder, "demo", "record", "pushed.jsonl", *where, "--keys", KEYS / "push_then_pick.keys")
    btuf(folder, "learn", "plain.toml", "plain.jsonl")
    btuf(folder, "learn", "both.toml", "plain.jsonl", "pushed.jsonl")
    return folder


def test_two_demonstrations_give_the_obstacle_chain_before_the_reach(obstacle):
    import tomllib

    nodes = tomllib.loads((obstacle / "both.toml").read_text())["nodes"]
    actions = nodes["S1"]["children"]
    chain = nodes[actions[1]]
    assert chain["role"] == "chained" and nodes[chain["children"][0]]["name"] == "ObstacleRemoved"
    assert nodes[actions[2]]["name"] == "ReachObjectWithArm"
    plain = tomllib.loads((obstacle / "plain.toml").read_text())["nodes"]
    assert not any(n.get("role") == "chained" for n in plain.values())  # the obstacle was never seen there


def test_the_two_demonstration_tree_handles_the_obstacle_and_the_first_alone_does_not(obstacle):
    vary = ("--scene", "pick_place_obstacle", "--vary", "obstacle.probability=0.5")
    assert _episodes(obstacle, "both.toml", 4, *vary)["goals"] == 4
    assert _episodes(obstacle, "plain.toml", 4, *vary)["goals"] < 4  # seeds 1-4: the obstacle is there in some


@pytest.mark.acceptance
def test_the_two_demonstration_tree_succeeds_in_95_percent_of_20_seeds(obstacle):
    vary = ("--scene", "pick_place_obstacle", "--vary", "obstacle.probability=0.5")
    assert _episodes(obstacle, "both.toml", 20, *vary)["goals"] >= 19
    assert _episodes(obstacle, "plain.toml", 20, *vary)["goals"] < 19


def test_adapting_by_a_demonstration_in_the_failed_runs_world(shown, tmp_path):
    (tmp_path / "p2.toml").write_bytes((shown / "pip.toml").read_bytes())
    proc = btuf(tmp_path, "run", "p2.toml", "--scene", "pick_place_obstacle", "--seed", "0", "--world", "w.json",
                "--json", check=1)
    assert json.loads(proc.stdout)["demonstrate"].endswith("--adapt")
    world = (tmp_path / "w.json").read_bytes()
    btuf(tmp_path, "demo", "record", "push.jsonl", "--world", "w.json", "--keys", KEYS / "push.keys")
    before = (tmp_path / "p2.toml").read_bytes()
    proc = btuf(tmp_path, "learn", "p2.toml", "push.jsonl", "--adapt")
    assert proc.stdout.split() == ["bc1", "c2", "bs1", "a7"]  # exactly the chain: one edit
    assert (tmp_path / "w.json").read_bytes() == world
    btuf(tmp_path, "run", "p2.toml", "--world", "w.json")  # the run in that world succeeds now
    btuf(tmp_path, "undo", "p2.toml")  # the adaptation is one edit, taken back as any other
    assert (tmp_path / "p2.toml").read_bytes() == before


def test_a_skill_the_library_lacks_is_taught_from_its_segment(tmp_path):
    btuf(tmp_path, "demo", "record", "grasp.jsonl", "--scene", "pick_place", "--seed", "0",
         "--keys", KEYS / "offcentre_grasp.keys")
    proc = btuf(tmp_path, "learn", "grasp.toml", "grasp.jsonl", check=2)
    assert "--teach-missing" in proc.stderr and not (tmp_path / "grasp.toml").exists()
    btuf(tmp_path, "learn", "grasp.toml", "grasp.jsonl", "--teach-missing")
    skill = tmp_path / "skills" / "TaughtObjectGraspedWithGripper.toml"
    assert skill.exists()
    btuf(tmp_path, "run", "grasp.toml", "--scene", "pick_place", "--seed", "0")  # the demonstration's seed
    first = skill.read_bytes(), (tmp_path / "grasp.toml").read_bytes()
    btuf(tmp_path, "learn", "grasp.toml", "grasp.jsonl", "--teach-missing", "--force")
    assert (skill.read_bytes(), (tmp_path / "grasp.toml").read_bytes()) == first


def test_a_demonstration_without_timeline_or_joints_is_replayed_to_learn(shown, tmp_path):
    lines = (shown / "pip.jsonl").read_text().splitlines()
    header = {k: v for k, v in json.loads(lines[0]).items() if k not in ("conditions", "world_facts")}
    rows = [{k: v for k, v in json.loads(line).items() if k not in ("facts", "joints")} for line in lines[1:]]
    (tmp_path / "bare.jsonl").write_text("\n".join(json.dumps(x) for x in [header, *rows]) + "\n")
    proc = btuf(tmp_path, "learn", "pip.toml", "bare.jsonl")
    assert "replaying it in pick_place" in proc.stderr
    assert (tmp_path / "pip.toml").read_bytes() == (shown / "pip.toml").read_bytes()
