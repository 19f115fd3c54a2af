"""btuf_pybullet.api, the public API for other plugins' skills: complete, documented, and
what its docstrings promise exists on a real world."""

import inspect
import math
import re
from pathlib import Path

import pytest

from btuf_pybullet import api
from treekit import OBSTACLE, PICK_PLACE, PLUGIN, ROOT


def test_every_public_name_exists_and_says_what_it_is():
    assert api.API_VERSION == "1.2"
    missing = [name for name in api.__all__ if not hasattr(api, name)]
    assert missing == []
    undocumented = [name for name in api.__all__
                    if (inspect.isclass(getattr(api, name)) or inspect.isfunction(getattr(api, name)))
                    and not inspect.getdoc(getattr(api, name))]
    assert undocumented == []
    assert "Stability" in api.__doc__ and "internal" in api.__doc__


def _named_members(cls) -> set[str]:
    """The members a class's docstring lists as public: ``name`` and :meth:`name`."""
    doc = inspect.getdoc(cls)
    public = doc[doc.index("Public"):]
    public = public.split("Everything else")[0]
    return set(re.findall(r"(?::meth:`|``)([a-z_][a-z0-9_]*)(?:`|``)", public)) - {"btuf_pybullet", "api", "none"}


@pytest.mark.parametrize("scene", [PICK_PLACE, OBSTACLE])
def test_the_members_the_docstrings_promise_are_there(world, scene):
    world.reset(scene, 0)
    for name in _named_members(api.World):
        assert hasattr(world, name), name
    for name in _named_members(api.Panda):
        assert hasattr(world.robot, name), name
    for name in ("plan", "precondition", "done_already", "watch", "guard", "succeeded", "default_timeout",
                 "obstacle_guard", "obstacle_links"):
        assert hasattr(api.MotionSkill, name), name
    if world.obstacle is None:
        assert world.obstacle_size is None
    else:
        assert world.obstacle_size == list(world.scene.obstacle.size)
    x0, x1, y0, y1 = world.table_footprint
    assert x0 < world.object_start[0] < x1 and world.table_bottom < world.table_top
    assert world.scene.robot.home == list(world.scene.robot.home)


@pytest.mark.parametrize("psi", [0.0, 0.6, math.pi / 2])
def test_the_documented_hand_yaw_convention(world, psi):
    """top_down(psi) points the hand down with the fingers closing along (sin psi, -cos psi, 0)
    (README: conventions), and reach_ik with the wrist_rest posture reaches it."""
    from btuf_pybullet.quiet_pybullet import p

    world.reset(PICK_PLACE, 0)
    target = [0.45, 0.0, world.table_top + 0.15]
    q, reason = api.reach_ik(world, target, api.top_down(psi), q7=api.wrist_rest(psi))
    assert reason is None
    world.robot.place_joints(q, api.FINGER_OPEN)  # test set-up only: skills never reset joints
    ee, _ = world.robot.ee()
    assert api.norm(api.sub(ee, target)) < api.IK_TOLERANCE and world.robot.pointing_down(0.01)
    a, b = (p.getLinkState(world.robot.body, link, physicsClientId=world.client)[4] for link in (9, 10))
    between = api.sub(a, b)
    along = api.scale(between, 1.0 / api.norm(between))
    assert abs(abs(api.dot(along, [math.sin(psi), -math.cos(psi), 0.0])) - 1.0) < 1e-3


def test_the_tutorial_shows_the_example_plugin_as_it_is():
    """The plugin README's chapter "A new skill for the PyBullet world" quotes every file."""
    readme = (Path(PLUGIN) / "README.md").read_text(encoding="utf-8")
    chapter = readme.split("## A new skill for the PyBullet world", 1)[1]
    example = Path(ROOT) / "plugins" / "btuf-example-pybullet"
    for name in ("pyproject.toml", "btuf_example_pybullet/__init__.py", "btuf_example_pybullet/behaviours.py"):
        assert (example / name).read_text(encoding="utf-8") in chapter, name


def test_a_world_built_for_no_pictures_refuses_them_until_the_next_reset_with_pictures(world):
    from btuf_cli.errors import SimulatorError

    try:
        world.pictures = False
        world.reset(PICK_PLACE, 0)
        with pytest.raises(SimulatorError, match="without its visual meshes"):
            world.frame("wide", 64, 48)
        world.pictures = True  # takes effect at the next reset, not in the world already built
        with pytest.raises(SimulatorError):
            world.frame("wide", 64, 48)
        world.reset(PICK_PLACE, 0)
        width, height, rgb = world.frame("wide", 64, 48)
        assert (width, height, len(rgb)) == (64, 48, 64 * 48 * 3)
    finally:
        world.pictures = True
