"""The PyBullet plugins installed from wheels (not editable) into a fresh environment:
btuf-pybullet's scenes ship with it, a skill written on its public API alone runs in
the phase-2 tree over 10 seeds, and a second plugin that registers ReachObjectWithArm
changes nothing for the experiment's trees."""

from __future__ import annotations

import json
import textwrap
import zipfile

import pytest

from btuf_testing import build_phase2, episode_counts
from venvkit import DEPENDENCIES, PLUGINS, btuf_source, build_wheel, check, fresh_env

pytestmark = pytest.mark.slow

#: A plugin that re-registers the default plugin's ReachObjectWithArm: its reach fails at once.
REACHER = {
    "pyproject.toml": """
        [build-system]
        requires = ["setuptools>=77"]
        build-backend = "setuptools.build_meta"

        [project]
        name = "btuf-reacher"
        version = "0.1.0"
        license = "MIT"

        [project.entry-points.btuf]
        reacher = "btuf_reacher"

        [tool.setuptools]
        packages = ["btuf_reacher"]
    """,
    "btuf_reacher/__init__.py": """
        from btuf_cli.api import Skill, hookimpl

        @hookimpl
        def btuf_register_skills(register):
            register(Skill("ReachObjectWithArm", "Another reach.", "btuf_reacher.behaviours:Reach",
                           simulators=("pybullet",), achieves=("ObjectReachedWithArm",)))
    """,
    "btuf_reacher/behaviours.py": """
        import py_trees

        class Reach(py_trees.behaviour.Behaviour):
            def __init__(self, world):
                super().__init__("Reach")

            def update(self):
                self.feedback_message = "the other plugin's reach"
                return py_trees.common.Status.FAILURE
    """,
}


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    pytest.importorskip("build")
    base = tmp_path_factory.mktemp("pybullet-plugins")
    reacher = base / "btuf-reacher"
    for name, text in REACHER.items():
        (reacher / name).parent.mkdir(parents=True, exist_ok=True)
        (reacher / name).write_text(textwrap.dedent(text), encoding="utf-8")
    wheels = {name: build_wheel(source, base / f"wheels-{name}") for name, source in (
        ("btuf", btuf_source(base / "src")), ("pybullet", PLUGINS / "btuf-pybullet"),
        ("push", PLUGINS / "btuf-example-pybullet"), ("reacher", reacher))}
    env = fresh_env(base, [wheels["btuf"], wheels["pybullet"]], DEPENDENCIES + ("pybullet", "numpy"))
    return {**env, "wheels": wheels}


def phase2(env, tree, *extra):
    """The phase-2 tree with the Makefile's edits (and more edits after them)."""
    run, btuf = env["run"], env["btuf"]
    build_phase2(lambda _folder, *args: check(run(btuf, *args), " ".join(args)), env["work"], tree)
    for args in extra:
        check(run(btuf, *args), " ".join(args))
    return env["work"] / tree


def phase3(env, tree, source):
    run, btuf = env["run"], env["btuf"]
    check(run(btuf, "new", tree, "--from", source, "--name", "pick-inspect-place-obstacle"), "new --from")
    check(run(btuf, "chain", tree, "--at", "1", "--condition", "ObstacleRemoved", "--action",
              "RemoveObstacleWithGripper"), "chain")
    return env["work"] / tree


def run_tree(env, tree, scene, *more):
    proc = env["run"](env["btuf"], "run", tree, "--scene", scene, "--json", *more)
    assert proc.returncode in (0, 1), proc.stderr
    data = json.loads(proc.stdout)
    return {k: data[k] for k in ("result", "ticks", "failed_node", "reason")} | {"runs": data.get("runs")}


def test_the_shipped_plugin_installs_with_its_scenes(env):
    names = zipfile.ZipFile(env["wheels"]["pybullet"]).namelist()
    assert {"btuf_pybullet/scenes/pick_place.toml", "btuf_pybullet/scenes/pick_place_obstacle.toml",
            "btuf_pybullet/api.py"} <= set(names)
    where = check(env["run"](env["python"], "-c", "import btuf_pybullet; print(btuf_pybullet.__file__)"), "import")
    assert where.stdout.strip().startswith(str(env["site"]))


def test_a_second_reach_changes_nothing_for_the_experiments_trees(env):
    run, btuf, work = env["run"], env["btuf"], env["work"]
    p2 = phase2(env, "p2.toml")
    p3 = phase3(env, "p3.toml", "p2.toml")
    assert 'plugin = "pybullet"' in p2.read_text()
    old = work / "p2-old.toml"  # as written before leaves recorded their plugin
    old.write_text("".join(line for line in p2.read_text().splitlines(True) if not line.startswith("plugin = ")))
    before = {"p2": run_tree(env, p2, "pick_place"), "p3": run_tree(env, p3, "pick_place_obstacle")}
    assert before["p2"]["result"] == before["p3"]["result"] == "SUCCESS", before

    check(run(env["python"], "-m", "pip", "install", "--no-deps", "--no-index", env["wheels"]["reacher"]), "pip")

    # btuf plugins reports the clash and how a bare name resolves; it is no error.
    listing = run(btuf, "plugins")
    assert listing.returncode == 0, listing.stderr
    assert ("skill ReachObjectWithArm (pybullet, reacher): a bare ReachObjectWithArm means "
            "pybullet:ReachObjectWithArm; write pybullet:ReachObjectWithArm or reacher:ReachObjectWithArm") in listing.stdout
    reacher = [p for p in json.loads(check(run(btuf, "plugins", "--json"), "plugins").stdout) if p["name"] == "reacher"]
    assert reacher[0]["conflicts"] == [{"kind": "skills", "name": "ReachObjectWithArm", "with": ["pybullet"],
                                        "bare": "pybullet"}]
    # The trees built before run as they did; the same edits build the same bytes.
    assert run_tree(env, p2, "pick_place") == before["p2"]
    assert run_tree(env, p3, "pick_place_obstacle") == before["p3"]
    assert run_tree(env, old, "pick_place") == before["p2"]
    assert phase2(env, "p2-again.toml").read_bytes() == p2.read_bytes()
    assert phase3(env, "p3-again.toml", "p2-again.toml").read_bytes() == p3.read_bytes()
    # A new bare edit means the default plugin's skill; the qualified name the other one.
    tree = work / "t.toml"
    check(run(btuf, "new", tree), "new")
    check(run(btuf, "add-action", tree, "ReachObjectWithArm"), "bare")
    check(run(btuf, "add-action", tree, "reacher:ReachObjectWithArm"), "qualified")
    leaves = {n["id"]: n for n in json.loads(check(run(btuf, "show", tree, "--json"), "show").stdout)["root"]
              ["children"][0]["children"][0]["children"][0]["children"]}
    assert (leaves["a1"]["plugin"], leaves["a2"]["plugin"]) == ("pybullet", "reacher")
    other = phase2(env, "other.toml", ("remove", "other.toml", "a2"),
                   ("add-action", "other.toml", "reacher:ReachObjectWithArm", "--at", "1"))
    ran = run_tree(env, other, "pick_place")
    assert ran["result"] == "FAILURE" and ran["reason"] == "reacher:ReachObjectWithArm failed: the other plugin's reach", ran


@pytest.mark.parametrize("episodes", episode_counts(full=10, quick=4))
def test_a_skill_on_the_public_api_runs_in_the_phase2_tree_over_seeds(env, episodes):
    run, btuf, python = env["run"], env["btuf"], env["python"]
    check(run(python, "-m", "pip", "install", "--no-deps", "--no-index", env["wheels"]["push"]), "pip install")
    source = (PLUGINS / "btuf-example-pybullet" / "btuf_example_pybullet" / "behaviours.py").read_text()
    imports = {line.split()[1] for line in source.splitlines() if line.startswith(("import ", "from "))}
    assert imports == {"__future__", "math", "btuf_pybullet"} and "from btuf_pybullet import api" in source
    tree = phase2(env, "push.toml", ("add-action", "push.toml", "PushObjectSideways", "--at", "1"))
    assert 'name = "PushObjectSideways"\nplugin = "push"' in tree.read_text()
    data = json.loads(check(run(btuf, "run", tree, "--scene", "pick_place", "--episodes", str(episodes), "--jobs", "2",
                                "--json"), f"{episodes} episodes").stdout)
    assert data["successes"] == episodes, [r["reason"] for r in data["runs"]]
    for episode in data["runs"]:
        moved = episode["world"]["object"]
        assert moved["on_table"] and 0.06 < moved["moved"] < 0.11, episode  # pushed 8 cm, placed back there
