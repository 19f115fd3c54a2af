"""The plugin's own test: btuf finds it, its declarations hold together, and a tree with its
skill and condition runs in the PyBullet world (real physics, a few seconds). Run it with
`python -m pytest tests` once the plugin is installed (`pip install -e .`)."""

import json
import os
import subprocess
import sys

PLUGIN = "push"


def btuf(folder, *args):
    """The installed btuf, in ``folder``, with a registry cache of its own."""
    env = dict(os.environ, BTUF_CACHE_DIR=str(folder / "cache"))
    return subprocess.run([sys.executable, "-m", "btuf_cli", *args], cwd=folder, env=env,
                          capture_output=True, text=True)


def test_btuf_finds_the_plugin_and_its_declarations_hold(tmp_path):
    listed = btuf(tmp_path, "plugins", "--json")
    assert listed.returncode == 0, listed.stderr
    mine = [p for p in json.loads(listed.stdout) if p["name"] == PLUGIN]
    assert mine and mine[0]["provides"] == {"skills": ["PushObjectSideways"], "conditions": ["ObjectPushedSideways"]}
    checked = btuf(tmp_path, "plugins", "--check")
    assert checked.returncode == 0, checked.stdout + checked.stderr


def test_the_skill_runs_in_the_simulator(tmp_path):
    for args in (["new", "push.toml"], ["add-condition", "push.toml", f"{PLUGIN}:ObjectPushedSideways"],
                 ["add-action", "push.toml", "FreeArmFromUnderneathTable"],
                 ["add-action", "push.toml", f"{PLUGIN}:PushObjectSideways"]):
        done = btuf(tmp_path, *args)
        assert done.returncode == 0, done.stderr
    run = btuf(tmp_path, "run", "push.toml", "--scene", "pick_place", "--seed", "0", "--json")
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert result["result"] == "SUCCESS" and result["goal_met"], result
