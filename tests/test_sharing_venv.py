"""Sharing across machines, each a fresh virtual environment with btuf installed from wheels:
a tree with a taught skill and a custom scene, packed here, unpacked into an empty folder
where btuf-pybullet is installed runs with the same result on the same seed; where it is
not, `run` names the missing plugin and its pip command. And `btuf init-plugin` → `pip
install` → `btuf plugins --check` → the new plugin's own test passes."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import pytest

from btuf_testing import PICK_INSPECT_PLACE, btuf_executable
from test_learning import demo_text
from venvkit import DEPENDENCIES, PLUGINS, btuf_source, build_wheel, check, fresh_env

pytestmark = pytest.mark.slow

SEED = "3"


@pytest.fixture(scope="module")
def envs(tmp_path_factory):
    pytest.importorskip("build")
    base = tmp_path_factory.mktemp("sharing")
    btuf = build_wheel(btuf_source(base / "src"), base / "wheels-btuf")
    pybullet = build_wheel(PLUGINS / "btuf-pybullet", base / "wheels-pybullet")
    modules = DEPENDENCIES + ("pybullet", "numpy", "pytest")
    return {"full": fresh_env(base / "full", [btuf, pybullet], modules),
            "bare": fresh_env(base / "bare", [btuf], modules)}


def here(folder, *args):
    """btuf of this checkout (the machine a tree is shared from)."""
    return subprocess.run([btuf_executable(), *map(str, args)], cwd=folder, capture_output=True, text=True)


def outcome(proc) -> dict:
    assert proc.returncode in (0, 1), proc.stderr
    data = json.loads(proc.stdout)
    return {k: data[k] for k in ("result", "ticks", "sim_time", "failed_node", "goal_met")}


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """A pick-and-place tree whose reach is taught from a demonstration, run once on a scene
    file of its own (the cube moved 1 cm), packed; and what that run gave."""
    src = tmp_path_factory.mktemp("shared-from")
    (src / "d.jsonl").write_text(demo_text())
    for args in (["teach", "LearnedReach", "d.jsonl", "--frame", "object", "--requires", "!ArmBlockedByTable",
                  "--achieves", "ObjectReachedWithArm"], ["new", "t.toml"], ["add-condition", "t.toml", "ObjectPlacedOnTable"],
                 *[["add-action", "t.toml", skill] for skill in PICK_INSPECT_PLACE if skill != "InspectObjectWhileLiftedFromTable"]):
        assert here(src, *args).returncode == 0, args
    assert here(src, "replace", "t.toml", "a2", "LearnedReach").returncode == 0
    scene = (PLUGINS / "btuf-pybullet" / "btuf_pybullet" / "scenes" / "pick_place.toml").read_text()
    assert "xy = [0.46, 0.0]" in scene
    (src / "custom.toml").write_text(scene.replace("xy = [0.46, 0.0]", "xy = [0.47, 0.01]"))
    result = outcome(here(src, "run", "t.toml", "--scene", "custom.toml", "--seed", SEED, "--json"))
    proc = here(src, "pack", "t.toml", "-o", "t.btuf")
    assert proc.returncode == 0, proc.stderr
    return src / "t.btuf", result


def test_a_packed_tree_runs_the_same_where_it_is_unpacked(envs, bundle):
    env = envs["full"]
    shutil.copy(bundle[0], env["work"] / "t.btuf")
    (env["work"] / "empty").mkdir()
    proc = check(env["run"](env["btuf"], "unpack", "t.btuf", "-d", "empty"), "unpack")
    assert proc.stdout == "empty/t.toml\n" and "still to install" not in proc.stderr
    assert sorted(os.listdir(env["work"] / "empty")) == ["manifest.json", "scenes", "skills", "t.toml", "t.xml"]
    (env["work"] / "elsewhere").mkdir()
    run = env["run"](env["btuf"], "run", "../empty/t.toml", "--scene", "../empty/scenes/custom.toml",
                     "--seed", SEED, "--json", folder="elsewhere")
    assert outcome(run) == bundle[1]
    # worker processes find the learned skill beside the tree too
    jobs = env["run"](env["btuf"], "run", "../empty/t.toml", "--scene", "../empty/scenes/custom.toml",
                      "--seed", SEED, "--episodes", "2", "--jobs", "2", "--json", folder="elsewhere")
    assert jobs.returncode in (0, 1) and json.loads(jobs.stdout)["episodes"] == 2, jobs.stderr
    needs = json.loads(check(env["run"](env["btuf"], "requires", "empty/t.toml", "--json"), "requires").stdout)
    assert [s["name"] for s in needs["skills"]] == ["LearnedReach"]


def test_where_btuf_pybullet_is_missing_run_names_it_and_its_pip_command(envs, bundle):
    env = envs["bare"]
    shutil.copy(bundle[0], env["work"] / "t.btuf")
    proc = check(env["run"](env["btuf"], "unpack", "t.btuf", "-d", "got"), "unpack")
    assert "still to install: plugin pybullet: pip install 'btuf-pybullet>=0.1'" in proc.stderr
    run = env["run"](env["btuf"], "run", "got/t.toml", "--scene", "got/scenes/custom.toml", "--seed", SEED)
    assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
    assert "pybullet" in run.stderr and "pip install 'btuf-pybullet>=0.1'" in run.stderr
    checked = env["run"](env["btuf"], "check", "got/t.toml", "--simulator", "null")
    assert "pip install 'btuf-pybullet>=0.1'" in checked.stdout + checked.stderr


@pytest.mark.parametrize("name, simulator", [("door", "null"), ("grip", "pybullet")])
def test_a_new_plugin_installs_is_checked_and_its_own_test_passes(envs, name, simulator):
    env = envs["full"]
    run, python = env["run"], env["python"]
    check(run(env["btuf"], "init-plugin", name, "--simulator", simulator, "-o", name), "init-plugin")
    # Built as pip would build it (the test's own setuptools: this environment is offline), then installed.
    wheel = build_wheel(env["work"] / name, env["work"] / f"wheel-{name}")
    check(run(python, "-m", "pip", "install", "--no-deps", "--no-index", wheel), "pip install")
    listed = check(run(env["btuf"], "plugins", "--check"), "plugins --check")
    assert "0 errors" in listed.stderr
    assert name in [p["name"] for p in json.loads(check(run(env["btuf"], "plugins", "--json"), "plugins").stdout)]
    tested = run(python, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"{name}/tests", timeout=300)
    assert tested.returncode == 0 and "2 passed" in tested.stdout, tested.stdout + tested.stderr
