"""The key scripts in examples/ that show whole tasks, recorded in real headless PyBullet (slow): each shows a
task, and its facts timeline says the task was done in the right order. They guard the
scripts against changes of the physics, the scenes and the facts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from btuf_cli.learning import demo
from btuf_testing import build_phase2, run_btuf

pytestmark = pytest.mark.slow

DEMOS = Path(__file__).resolve().parent.parent / "examples"
PICK = ["ObjectReachedWithArm", "ObjectGraspedWithGripper", "ObjectLiftedFromTable",
        "ObjectInspectedWhileLiftedFromTable", "ObjectPlacedOnTable"]
DONE = {"ObjectPlacedOnTable", "ObjectInspectedWhileLiftedFromTable"}


def record(out: Path, script: str, *where) -> demo.Demo:
    code, _, err = run_btuf("demo", "record", out, "--keys", DEMOS / script, *where)
    assert code == 0, err
    return demo.read(out)


def became(shown: demo.Demo) -> list[str]:
    """The conditions in the order they first became true after the first sample."""
    order, before = [], shown.samples[0].facts
    for s in shown.samples[1:]:
        order += sorted(name for name in s.facts - before if name not in order)
        before = s.facts
    return order


def first_true(shown: demo.Demo, name: str) -> int:
    return next(i for i, s in enumerate(shown.samples) if name in s.facts)


@pytest.mark.parametrize("where", [("--scene", "pick_place"),
                                   ("--scene", "pick_place_obstacle", "--vary", "obstacle.probability=0")])
def test_pick_inspect_place_does_the_task_in_order(tmp_path, where):
    shown = record(tmp_path / "pip.jsonl", "pick_inspect_place.keys", *where, "--seed", "0")
    assert [name for name in became(shown) if name in PICK] == PICK
    assert DONE <= shown.samples[-1].facts
    # the world began with the arm tucked under the table; the session starts with it at home
    assert "ArmBlockedByTable" in shown.world_facts and "ArmBlockedByTable" not in shown.samples[0].facts
    if "--vary" in where:  # without its obstacle the scene puts the cube where pick_place does
        assert shown.vary == {"obstacle.probability": 0.0} and "--vary obstacle.probability=0" in shown.header["source"]
        plain = record(tmp_path / "plain.jsonl", "pick_inspect_place.keys", "--scene", "pick_place")
        assert shown.bodies == plain.bodies


def test_push_then_pick_clears_the_obstacle_first_and_keeps_it_clear(tmp_path):
    shown = record(tmp_path / "ptp.jsonl", "push_then_pick.keys", "--scene", "pick_place_obstacle", "--seed", "0")
    assert "obstacle" in shown.bodies and "ObstacleRemoved" not in shown.world_facts
    cleared = first_true(shown, "ObstacleRemoved")
    assert cleared < first_true(shown, "ObjectReachedWithArm")
    assert all("ObstacleRemoved" in s.facts for s in shown.samples[cleared:])
    assert [name for name in became(shown) if name in PICK] == PICK
    assert DONE <= shown.samples[-1].facts


def test_an_off_centre_grasp_never_reaches_the_cube_yet_does_the_task(tmp_path):
    shown = record(tmp_path / "oc.jsonl", "offcentre_grasp.keys", "--scene", "pick_place", "--seed", "0")
    assert not any("ObjectReachedWithArm" in s.facts for s in shown.samples)
    assert [name for name in became(shown) if name in PICK] == PICK[1:]
    assert DONE <= shown.samples[-1].facts


def test_the_thesis_loop_a_push_recorded_in_the_failed_runs_world(tmp_path):
    def btuf(folder, *args):
        code, _, err = run_btuf(*args[:1], folder / args[1], *args[2:])
        assert code == 0, (args, err)

    build_phase2(btuf, tmp_path)
    tree, world = tmp_path / "p2.toml", tmp_path / "w.json"
    code, out, err = run_btuf("run", tree, "--scene", "pick_place_obstacle", "--seed", "0", "--world", world, "--json")
    assert code == 1 and json.loads(out)["failed_node"] == "a2", err  # the reach, stopped at the obstacle
    saved = world.read_bytes()
    shown = record(tmp_path / "push.jsonl", "push.keys", "--world", world)
    assert world.read_bytes() == saved  # only read
    assert shown.header["scene"] == "pick_place_obstacle" and "--world" in shown.header["source"]
    assert shown.world_facts == frozenset()  # the failed run's reset left the arm at home, the obstacle in place
    facts = [sorted(s.facts) for s in shown.samples]
    assert [f for i, f in enumerate(facts) if i == 0 or f != facts[i - 1]] == [[], ["ObstacleRemoved"]]
    code, _, err = run_btuf("demo", "facts", tmp_path / "push.jsonl", "--world", world, "-o", tmp_path / "re.jsonl")
    assert code == 0 and world.read_bytes() == saved, err
    assert demo.read(tmp_path / "re.jsonl").world_facts == frozenset()  # measured in the restored world
    code, _, err = run_btuf("chain", tree, "-c", "ObstacleRemoved", "-a", "RemoveObstacleWithGripper", "--at", "1")
    assert code == 0, err
    code, _, err = run_btuf("run", tree, "--world", world)
    assert code == 0, err
