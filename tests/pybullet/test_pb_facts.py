"""The facts, measured from physics alone: a person's demonstration makes them true as a
skill does, and every skill's declared requires/achieves/violates agree with what is
measured around its execution in real runs."""

from pathlib import Path

import pytest
from py_trees.common import Status

import treekit
from btuf_cli.learning import keys, teleop
from btuf_pybullet import board, plugin, skills
from treekit import OBSTACLE, PICK_PLACE

ROOT = Path(treekit.ROOT)
FACTS = [c.name for c in plugin.CONDITIONS]
DECLARED = {s.name: s for s in plugin.SKILLS}
# Facts a skill may make true without declaring them (a declared fact must always follow):
# the Idler opens the gripper, and a cube it held standing on the table is then placed.
# Leaving them out only makes btuf check more cautious; undeclared facts made false are errors.
INCIDENTAL = {("Idler", "ObjectPlacedOnTable")}


def measure(world) -> dict:
    """Every condition of the plugin, now: name -> holds."""
    return {name: treekit.node(world, name).test() is None for name in FACTS}


def holds(fact: str, facts: dict) -> bool:
    return facts[fact.lstrip("!")] != fact.startswith("!")


def executions(world, actions, max_ticks=3000):
    """Run the actions in order (the guided structure without a goal condition, so each runs
    to its end) and measure the facts before each skill's first tick and after its last."""
    root, behaviour = treekit.guided(world, actions, goals=())
    leaves = [n for n in root.iterate() if isinstance(n, skills.MotionSkill)]
    facts, started, done = measure(world), {}, []
    for _ in range(max_ticks):
        before = {id(n): n.status for n in leaves}
        root.tick_once()
        now = measure(world)
        for n in leaves:
            if before[id(n)] == Status.INVALID and n.status != Status.INVALID:
                started[id(n)] = facts
            if n.status in (Status.SUCCESS, Status.FAILURE) and id(n) in started:
                done.append((type(n).__name__, n.status, started.pop(id(n)), now))
        if root.status != Status.RUNNING:
            break
        world.step()
        facts = measure(world)
    return behaviour.status, done


@pytest.mark.slow
@pytest.mark.parametrize("scene, seed, actions", [
    (OBSTACLE, 0, ["FreeArmFromUnderneathTable", "RemoveObstacleWithGripper"] + treekit.PICK_INSPECT_PLACE[1:]),
    (PICK_PLACE, 1, treekit.PICK_INSPECT_PLACE[:4] + ["PlaceObjectFurtherAwayOnTable", "Idler", "ReachObjectWithArm",
                                                      "GraspObjectWithGripper"]),
])
def test_every_skill_does_what_it_declares(world, scene, seed, actions):
    world.reset(scene, seed)
    status, done = executions(world, actions)
    assert status == Status.SUCCESS
    ran = {name for name, *_ in done}
    problems = []
    for name, result, before, after in done:
        assert result == Status.SUCCESS, name
        skill = DECLARED[name]
        problems += [f"{name} started without {f}" for f in skill.requires if not holds(f, before)]
        problems += [f"{name} ended without {f}" for f in skill.achieves if not holds(f, after)]
        for fact in FACTS:
            if before[fact] == after[fact]:
                continue
            made = fact if after[fact] else "!" + fact
            if (name, made) in INCIDENTAL:
                continue
            if made not in skill.achieves and (after[fact] or fact not in skill.violates):
                problems.append(f"{name} made {made} and declares neither achieving nor violating it")
    assert problems == []
    if scene == PICK_PLACE:  # together the two runs execute every skill of the plugin
        assert ran | {"RemoveObstacleWithGripper", "InspectObjectWhileLiftedFromTable",
                      "PlaceObjectOnTable"} == set(DECLARED)


def test_a_grasp_keeps_the_object_reached(world):
    """Closing the fingers on the object leaves the gripper around it: no fact is lost."""
    world.reset(PICK_PLACE, 0)
    for name in treekit.PICK_INSPECT_PLACE[:2]:
        assert treekit.tick_until_done(world, treekit.node(world, name))[0] == Status.SUCCESS
    assert measure(world)["ObjectReachedWithArm"]
    assert treekit.tick_until_done(world, skills.GraspObjectWithGripper(world))[0] == Status.SUCCESS
    assert measure(world)["ObjectReachedWithArm"] and measure(world)["ObjectGraspedWithGripper"]


@pytest.mark.slow
def test_a_person_shows_the_task_and_the_world_measures_inspected_and_placed(world):
    """The key script of examples/ teleoperates pick, inspect (turn and roll in front of the
    camera) and place, with no skill running: both history facts become true, in order."""
    world.reset(PICK_PLACE, 0)
    script = keys.Script(keys.read(ROOT / "examples" / "pick_inspect_place.keys"))
    seen = []
    step = world.step

    def measured_step():
        step()
        facts = measure(world)
        seen.append((facts["ObjectInspectedWhileLiftedFromTable"], facts["ObjectPlacedOnTable"]))

    world.step = measured_step
    try:
        teleop.session(world, script)
    finally:
        del world.step
    assert seen[0] == (False, False) and seen[-1] == (True, True)
    first_inspected = seen.index((True, False))
    assert first_inspected < seen.index((True, True))
    assert {"+x", "-x", "+y", "-z"} <= world.handling.faces  # turned both ways and rolled towards the camera
    assert board.read(board.OBJECT_PLACED) is True and board.read(board.OBJECT_INSPECTED) is True


def test_a_cube_dropped_from_the_hand_is_not_placed(world):
    """Resting on the table is not enough: the hand must have let go of it there."""
    world.reset(PICK_PLACE, 0)
    for name in treekit.PICK_INSPECT_PLACE[:4]:
        assert treekit.tick_until_done(world, treekit.node(world, name))[0] == Status.SUCCESS
    world.robot.grip(0.04)  # let go in the air
    for _ in range(90):
        world.step()
    facts = measure(world)
    assert not facts["ObjectGraspedWithGripper"] and not facts["ObjectPlacedOnTable"]
    assert "not been put down" in treekit.node(world, "ObjectPlacedOnTable").test()


def test_the_handling_history_survives_a_world_file(world):
    world.reset(PICK_PLACE, 0)
    world.handling.held, world.handling.faces, world.handling.in_view = True, {"+x", "-y"}, 2.0
    saved = world.save()
    world.reset(PICK_PLACE, 0)
    world.restore(PICK_PLACE, 0, saved)
    assert world.handling.save() == saved["handling"]


def test_tilt_and_roll_tip_the_fingers_the_way_the_key_help_says(world):
    from btuf_pybullet import geom

    for jog, axis, sign in (({"tilt": 0.5}, 0, +1), ({"roll": 0.5}, 1, +1), ({"roll": -0.5}, 1, -1)):
        world.reset(PICK_PLACE, 0)
        world.teleop_start()
        for _ in range(30):  # 1 s held: 0.5 rad
            world.teleop(jog)
            world.step()
        fingers = geom.rotate(world.robot.ee()[1], (0.0, 0.0, 1.0))  # where the fingers point
        assert sign * fingers[axis] > 0.35 and fingers[2] < -0.8, (jog, fingers)


def test_a_world_file_without_the_history_starts_it_from_what_the_world_shows(world):
    world.reset(PICK_PLACE, 0)
    saved = world.save()
    del saved["handling"]  # written before the world kept one
    world.restore(PICK_PLACE, 0, saved)
    assert world.handling.held is False and not measure(world)["ObjectPlacedOnTable"]
