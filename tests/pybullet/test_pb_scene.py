"""Scene files: the shipped ones load; every kind of mistake is one clear BtufError line."""

import os

import pytest

from btuf_cli.api import BtufError
from btuf_pybullet.scene import load_scene
from treekit import OBSTACLE, PICK_PLACE, SCENES

BASE = open(PICK_PLACE, encoding="utf-8").read()


def write(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def error(tmp_path, text):
    with pytest.raises(BtufError) as info:
        load_scene(write(tmp_path, text))
    message = str(info.value)
    assert message.startswith("scene.toml: ")
    assert "\n" not in message
    return message


def test_shipped_scenes_load_and_symlinks_resolve():
    a = load_scene(PICK_PLACE)
    b = load_scene(OBSTACLE)
    assert a.name == "pick_place" and a.obstacle is None
    assert b.name == "pick_place_obstacle" and b.obstacle.probability == 1.0
    assert a.object.randomize.yaw == [-0.3, 0.3]
    for name in ("pick_place.toml", "pick_place_obstacle.toml"):
        link = os.path.join(SCENES, name)
        assert os.path.islink(link) and not os.path.isabs(os.readlink(link))


def test_defaults_fill_missing_sections(tmp_path):
    scene = load_scene(write(tmp_path, 'format = 1\nname = "minimal"\n'))
    assert scene.physics.steps_per_tick == 8 and scene.robot.start == "tucked"
    assert scene.object.randomize.x == [0.0, 0.0]


@pytest.mark.parametrize(
    "text, expected",
    [
        ('name = "x"\n', "missing required key 'format'"),
        ('format = 2\nname = "x"\n', "format = 2 is out of range"),
        ('format = 1\nname = "x"\ncolour = 1\n', "unknown key 'colour'"),
        ('format = 1\nname = "x"\n[robot]\nbase = [0, 0]\n', "robot.base must be a list of 3 numbers"),
        ('format = 1\nname = "x"\n[robot]\nspeed = 3\n', "unknown key [robot] 'speed'"),
        ('format = 1\nname = "x"\n[robot]\nstart = "flying"\n', "robot.start must be one of"),
        ('format = 1\nname = "x"\n[object]\nmass = -1.0\n', "object.mass = -1.0 is out of range"),
        ('format = 1\nname = "x"\n[object]\nmass = "heavy"\n', "object.mass must be a number"),
        ('format = 1\nname = "x"\n[object]\nmass = true\n', "object.mass must be a number"),
        ('format = 1\nname = "x"\n[object.randomize]\nx = [0.1, -0.1]\n', "low end is above the high end"),
        ('format = 1\nname = "x"\n[object.randomize]\nz = [0, 1]\n', "unknown key [object.randomize] 'z'"),
        ('format = 1\nname = "x"\n[obstacle]\nprobability = 1.5\n', "obstacle.probability = 1.5 is out of range"),
        ('format = 1\nname = "x"\n[physics]\nsteps_per_tick = 0.5\n', "physics.steps_per_tick must be an integer"),
        ('format = 1\nname = "x"\nrobot = 3\n', "[robot] must be a table"),
        ('format = 1\nname = "x"\n[table]\nurdf = "no/such.urdf"\n', "table.urdf = 'no/such.urdf' not found"),
        ('format = 1\nname = = "x"\n', "not valid TOML"),
        ("format = 1\nname = " + "[" * 100000 + "]" * 100000 + "\n", "not valid TOML (nested too deeply)"),
        ("format = " + "9" * 5000 + '\nname = "x"\n', "not valid TOML (a number of too many digits)"),
        ('format = 1\nname = "x"\n[object]\nmass = nan\n', "object.mass must be a number"),
        ('format = 1\nname = "x"\n[object]\nmass = inf\n', "object.mass must be a number"),
    ],
)
def test_invalid_scenes(tmp_path, text, expected):
    assert expected in error(tmp_path, text)


def test_missing_file(tmp_path):
    with pytest.raises(BtufError, match="scene file not found"):
        load_scene(str(tmp_path / "nope.toml"))


def test_urdf_next_to_scene_wins(tmp_path):
    (tmp_path / "mine.urdf").write_text("<robot name='x'/>")
    scene = load_scene(write(tmp_path, BASE.replace('urdf = "table/table.urdf"', 'urdf = "mine.urdf"')))
    assert scene.table.urdf_path == str(tmp_path / "mine.urdf")


def test_a_binary_scene_file_is_one_line(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(BtufError, match="not a text file"):
        load_scene(str(path))


def test_a_urdf_that_is_not_one_is_bad_input(tmp_path):
    (tmp_path / "cube.urdf").write_text("not a robot description")
    assert "object.urdf = 'cube.urdf' is not a URDF file" in error(
        tmp_path, BASE.replace('urdf = "cube_small.urdf"', 'urdf = "cube.urdf"'))
