"""The plugin's registrations: names, facts, parameters, scenes; and importing it stays cheap."""

import importlib
import os
import subprocess
import sys

from btuf_cli.api import Condition, Param, Scene, Simulator, Skill
from btuf_pybullet import plugin
from treekit import PLUGIN, ROOT

SKILLS = {
    "FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper", "LiftObjectFromTableWithArm",
    "InspectObjectWhileLiftedFromTable", "PlaceObjectOnTable", "PlaceObjectFurtherAwayOnTable",
    "RemoveObstacleWithGripper", "Idler",
}
CONDITIONS = {
    "ObstacleRemoved", "ObjectReachedWithArm", "ObjectGraspedWithGripper", "ObjectLiftedFromTable",
    "ObjectInspectedWhileLiftedFromTable", "ObjectPlacedOnTable", "ArmBlockedByTable",
}


def collect(hook):
    out = []
    hook(out.append)
    return out


def test_registers_the_handout_skills_and_conditions():
    skills = {s.name: s for s in collect(plugin.btuf_register_skills)}
    conditions = {c.name: c for c in collect(plugin.btuf_register_conditions)}
    assert set(skills) == SKILLS and set(conditions) == CONDITIONS
    for record in list(skills.values()) + list(conditions.values()):
        assert isinstance(record, (Skill, Condition))
        assert record.simulators == ("pybullet",)
        assert isinstance(record.factory, str) and ":" in record.factory
        assert record.description and "\n" not in record.description
        assert all(isinstance(p, Param) for p in record.params)
        facts = record.requires + record.achieves + record.violates
        assert all(f.lstrip("!") in CONDITIONS for f in facts), record.name


def test_facts_match_the_thesis_dependencies():
    skills = {s.name: s for s in collect(plugin.btuf_register_skills)}
    assert skills["ReachObjectWithArm"].requires == ("!ArmBlockedByTable", "ObstacleRemoved")
    assert skills["ReachObjectWithArm"].achieves == ("ObjectReachedWithArm",)
    assert skills["FreeArmFromUnderneathTable"].achieves == ("!ArmBlockedByTable",)
    assert skills["RemoveObstacleWithGripper"].achieves == ("ObstacleRemoved",)
    assert skills["GraspObjectWithGripper"].requires == ("ObjectReachedWithArm",)
    assert skills["GraspObjectWithGripper"].achieves == ("ObjectGraspedWithGripper",)
    assert "ObjectPlacedOnTable" in skills["PlaceObjectFurtherAwayOnTable"].achieves
    params = {p.name: p for p in skills["PlaceObjectFurtherAwayOnTable"].params}
    assert params["dx"].type is float and params["dx"].default == 0.10
    assert {p.name for p in skills["Idler"].params} >= {"speed", "timeout"}


def test_factories_resolve_and_accept_their_params():
    import inspect

    for record in collect(plugin.btuf_register_skills) + collect(plugin.btuf_register_conditions):
        module, attr = record.factory.split(":")
        factory = getattr(importlib.import_module(module), attr)
        accepted = inspect.signature(factory).parameters
        for param in record.params:
            assert param.name in accepted, (record.name, param.name)
    sims = collect(plugin.btuf_register_simulators)
    assert [s.name for s in sims] == ["pybullet"] and isinstance(sims[0], Simulator)
    module, attr = sims[0].factory.split(":")
    assert callable(getattr(importlib.import_module(module), attr))


def test_scenes_are_absolute_paths_inside_the_package():
    scenes = collect(plugin.btuf_register_scenes)
    assert {s.name for s in scenes} == {"pick_place", "pick_place_obstacle"}
    for scene in scenes:
        assert isinstance(scene, Scene) and scene.simulator == "pybullet"
        assert os.path.isabs(scene.path) and os.path.isfile(scene.path)
        assert os.path.join("btuf_pybullet", "scenes") in scene.path


def test_importing_the_plugin_imports_nothing_heavy():
    code = (
        "import sys, btuf_pybullet.plugin as p\n"
        "p.btuf_register_skills(lambda r: None); p.btuf_register_scenes(lambda r: None)\n"
        "heavy = [m for m in ('pybullet', 'numpy', 'py_trees') if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([ROOT, PLUGIN]))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == ""


def test_package_metadata_declares_the_entry_point():
    import tomllib

    with open(os.path.join(PLUGIN, "pyproject.toml"), "rb") as handle:
        meta = tomllib.load(handle)
    assert meta["project"]["name"] == "btuf-pybullet" and meta["project"]["version"] == "0.1.0"
    assert meta["project"]["entry-points"]["btuf"] == {"pybullet": "btuf_pybullet.plugin"}
    assert "*.toml" in meta["tool"]["setuptools"]["package-data"]["btuf_pybullet.scenes"]
