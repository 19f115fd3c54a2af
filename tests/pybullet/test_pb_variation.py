"""Scene overrides (--vary/--grid) and disturbances (--disturb) in the PyBullet world:
the schema's checks without physics, and their physical effect in a real world."""

from __future__ import annotations

import pytest

from btuf_cli.api import BtufError
from btuf_pybullet.scene import VARIABLES, apply_overrides, bounds, load_scene, parse_disturbance
from treekit import OBSTACLE, PICK_PLACE


def test_every_variable_field_is_in_the_schema_and_reaches_the_scene():
    for path in VARIABLES:
        low, high = bounds(path)
        middle = round((low + high) / 2 + 0.01, 6)
        scene = load_scene(OBSTACLE, {path: middle})
        section, key, _ = VARIABLES[path]
        node = scene
        for part in section.split("."):
            node = getattr(node, part)
        assert getattr(node, key) in (middle, [middle, middle]), path


def test_overrides_are_checked_like_the_scene_file():
    with pytest.raises(BtufError, match=r"'object.colour' cannot be varied; variable fields: object.mass"):
        load_scene(PICK_PLACE, {"object.colour": 1.0})
    with pytest.raises(BtufError, match=r"object.mass = 9.0 is out of range \[0.001, 5\]"):
        load_scene(PICK_PLACE, {"object.mass": 9.0})
    with pytest.raises(BtufError, match="has no \\[obstacle\\]"):
        load_scene(PICK_PLACE, {"obstacle.probability": 0.5})


@pytest.mark.parametrize("text, at, action, delay", [
    ("obstacle.appear@2.5", 2.5, None, 0.0),
    ("obstacle.appear@ReachObjectWithArm", None, "ReachObjectWithArm", 0.0),
    ("object.impulse=0,0.3,0@LiftObjectFromTableWithArm+0.25", None, "LiftObjectFromTableWithArm", 0.25),
    ("object.move=0.5,0.1,0.7@3", 3.0, None, 0.0),
])
def test_disturbances_parse(text, at, action, delay):
    d = parse_disturbance(text)
    assert (d.at, d.action, d.delay) == (at, action, delay)


def test_disturbances_from_the_scene_and_the_command_line_add_up(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(open(OBSTACLE).read().replace('description =', 'disturb = ["obstacle.appear@1"]\ndescription ='))
    loaded = apply_overrides(load_scene(str(scene)), {"disturb": ["object.impulse=0,0,1@2"]})
    assert [d.what for d in loaded.disturb] == ["obstacle.appear", "object.impulse"]
    scene.write_text(open(OBSTACLE).read().replace('description =', 'disturb = ["nonsense"]\ndescription ='))
    with pytest.raises(BtufError, match="s.toml: disturbance 'nonsense' is not understood"):
        load_scene(str(scene))


def test_the_probability_changes_nothing_but_whether_the_obstacle_is_there(world):
    world.reset(OBSTACLE, 3)
    cube = world.object_pose()[0]
    there = world.obstacle is not None
    world.reset(OBSTACLE, 3, {"obstacle.probability": 0.0})
    assert world.obstacle is None and world.object_pose()[0] == cube and there
    world.reset(OBSTACLE, 3, {"object.mass": 0.4, "object.position.x": 0.05})
    from btuf_pybullet.quiet_pybullet import p

    assert p.getDynamicsInfo(world.object, -1, physicsClientId=world.client)[0] == pytest.approx(0.4)
    assert world.object_pose()[0][0] == pytest.approx(0.46 + 0.05, abs=1e-6)


def test_the_obstacle_appears_when_its_time_comes(world):
    world.reset(OBSTACLE, 0, {"disturb": ["obstacle.appear@0.2"]})
    assert world.obstacle is None
    for _ in range(3):
        world.step()
    assert world.obstacle is None
    for _ in range(5):
        world.step()
    assert world.obstacle is not None and world.state()["disturbances"][0]["what"] == "obstacle.appear@0.2"
    assert world.state()["obstacle"]["on_table"]


def test_an_impulse_knocks_the_cube_physically(world):
    """0.1 N s on the 0.1 kg cube: 1 m/s, which friction (mu = 1) stops after v^2 / (2 mu g) = 5.1 cm."""
    world.reset(PICK_PLACE, 0, {"disturb": ["object.impulse=0,0.1,0@0.1"]})
    start = world.object_pose()[0]
    for _ in range(30):
        world.step()
    moved = world.object_pose()[0]
    assert moved[1] - start[1] == pytest.approx(1.0 / (2 * 9.81), rel=0.2)
    assert abs(moved[0] - start[0]) < 0.005 and world.disturbed[0]["time"] == pytest.approx(0.1, abs=0.04)


def test_the_operator_moves_the_cube(world):
    world.reset(PICK_PLACE, 0, {"disturb": ["object.move=0.6,0.1,0.66@0.1"]})
    for _ in range(20):
        world.step()
    x, y, z = world.object_pose()[0]
    assert (x, y) == (pytest.approx(0.6, abs=0.005), pytest.approx(0.1, abs=0.005))
    assert z == pytest.approx(world.table_top + world.object_size / 2, abs=0.003)  # dropped onto the table


def test_a_world_file_carries_its_disturbances_on_and_none_happens_twice(world, tmp_path):
    """Saved after the obstacle appeared and during a slip, restored: the obstacle is there,
    the grip is still slack until the slip ends, and only the impulse still to come happens."""
    import json

    from btuf_pybullet.world import SLIP_FORCE

    scene = tmp_path / "s.toml"
    scene.write_text(open(OBSTACLE).read().replace(
        'description =', 'disturb = ["obstacle.appear@0.2", "object.slip=1.0@0.3", "object.impulse=0,0.1,0@2"]\n'
                         'description ='))
    world.reset(str(scene), 0)
    grip = world.robot.grip_force
    while world.time < 0.45:
        world.step()
    saved = json.loads(json.dumps(world.save()))
    while world.time < 2.5:
        world.step()
    straight_on = world.object_pose()[0]
    world.restore(str(scene), 0, saved)
    assert world.obstacle is not None and world.robot.grip_force == SLIP_FORCE
    assert [d.what for d in world.pending] == ["object.impulse"] and world.disturbed == []
    while world.time < 1.4:
        world.step()
    assert world.robot.grip_force == grip
    while world.time < 2.5:
        world.step()
    assert [d["what"] for d in world.disturbed] == ["object.impulse=0,0.1,0@2"]
    assert max(abs(a - b) for a, b in zip(world.object_pose()[0], straight_on)) < 1e-3
    world.reset(PICK_PLACE, 0)
    old = {k: v for k, v in world.save().items() if k != "disturb"}  # a world file of btuf 0.1
    world.restore(PICK_PLACE, 0, old)
    assert world.pending == [] and world.robot.grip_force == grip
