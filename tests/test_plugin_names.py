"""Messages about a leaf name its plugin: a recorded plugin that is gone (with the
distribution to install, when btuf remembers it), a skill whose constructor raised, and a
failed run's advice (without suggesting --debug when it is on already)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import types
from dataclasses import replace
from pathlib import Path

import null_promises
from btuf_cli.analysis import check
from btuf_cli.api import Skill, hookimpl
from btuf_cli.document import edits
from btuf_cli.plugins.registry import load_registry
from btuf_cli.running import suggest
from btuf_cli.running.engine import Failure
from btuf_testing import btuf_executable, make_dist, run_btuf

NULL = ("--simulator", "null")


def test_a_recorded_plugin_that_is_gone_is_named_with_its_distribution(tmp_path):
    """Built while the distribution was installed, the tree's leaf records its plugin; once
    it is uninstalled, run and check say so and what to install - never another plugin's skill."""
    site = tmp_path / "site"
    site.mkdir()
    make_dist(site, "null_promises", Path(null_promises.__file__).read_text(encoding="utf-8"))
    path = os.pathsep.join(p for p in (str(site), os.environ.get("PYTHONPATH", "")) if p)
    env = dict(os.environ, PYTHONPATH=path, BTUF_CACHE_DIR=str(tmp_path / "cache"))

    def cli(*args):
        return subprocess.run([btuf_executable(), *map(str, args)], cwd=tmp_path, capture_output=True, text=True,
                              env=env)

    for args in (("new", "t.toml"), ("add-condition", "t.toml", "Done"), ("add-action", "t.toml", "Do")):
        assert cli(*args).returncode == 0
    before = (tmp_path / "t.toml").read_bytes()
    shutil.rmtree(site)
    proc = cli("run", "t.toml", *NULL)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr == ("btuf: error: plugin 'null_promises' is not installed (the tree's leaf c1 Done? needs it); "
                           "it comes with the distribution null_promises: pip install null_promises\n")
    proc = cli("check", "t.toml", *NULL, "--json")
    messages = [f["message"] for f in json.loads(proc.stdout)["findings"] if f["rule"] == "unknown-leaf"]
    assert "plugin 'null_promises' is not installed (the tree's leaf a1 Do needs it)" in messages[-1]
    assert (tmp_path / "t.toml").read_bytes() == before


def test_a_missing_plugin_btuf_never_saw_is_named_without_a_guess():
    registry = load_registry(no_plugins=True)
    tree, _ = edits.add_leaf(edits.new_guided("t"), "action", "Wait")
    tree = tree.with_nodes({"a1": replace(tree.nodes["a1"], plugin="edgepush")})
    (finding,) = [f for f in check.check(tree, registry, "null").findings if f.rule == "unknown-leaf"]
    assert finding.message == "plugin 'edgepush' is not installed (the tree's leaf a1 Wait needs it)"


BROKEN = types.ModuleType("shaky")


def _raise(world, **params):
    raise RuntimeError("no gripper here")


@hookimpl
def _skills(register):
    register(Skill("Wobble", "Raises when built.", _raise, simulators=("null",)))


BROKEN.btuf_register_skills = _skills


def test_a_constructor_error_names_the_plugin_and_the_skill():
    from btuf_cli.plugins.builtin_behaviours import NullWorld
    from btuf_cli.running import compile as compiler

    registry = load_registry(no_plugins=True, extra=[("shaky", BROKEN)])
    tree, _ = edits.add_leaf(edits.new_guided("t"), "action", "shaky:Wobble")
    world = NullWorld()
    world.reset(None, 0)
    try:
        compiler.build(compiler.plan(tree, registry, "null"), world)
    except check.BtufError as exc:
        assert exc.code == 3
        assert str(exc) == "node a1: skill 'Wobble' of plugin 'shaky' could not be built: RuntimeError: no gripper here"
    else:
        raise AssertionError("the constructor's error was lost")


def test_debug_is_not_suggested_when_it_is_on():
    registry = load_registry(no_plugins=True)
    tree, _ = edits.add_leaf(edits.new_guided("t"), "action", "Wait")
    failure = Failure("a1", "Wait raised", "error")
    (plain,) = suggest.suggest(tree, "t.toml", registry, "null", failure, NULL)
    assert plain[0] == "btuf --debug run t.toml --simulator null"
    assert suggest.suggest(tree, "t.toml", registry, "null", failure, NULL, debug=True) == []


def test_a_run_with_debug_suggests_no_debug_run(tmp_path):
    tree = tmp_path / "t.toml"
    for args in (("new", tree), ("add-action", tree, "Raise")):
        assert run_btuf(*args)[0] == 0
    code, out, _ = run_btuf("--debug", "run", tree, *NULL, "--json")
    assert "--debug" not in " ".join(json.loads(out)["suggestions"])


ELSEWHERE = types.ModuleType("elsewhere")


@hookimpl
def _elsewhere_skills(register):
    register(Skill("Open", "Needs the key.", "x:y", simulators=("null",), requires=("Done",)))


ELSEWHERE.btuf_register_skills = _elsewhere_skills


def test_findings_and_failures_name_a_third_party_plugin():
    registry = load_registry(no_plugins=True, extra=[("null_promises", null_promises), ("elsewhere", ELSEWHERE)])
    tree, _ = edits.add_leaf(edits.new_guided("t"), "action", "elsewhere:Open")
    (finding,) = [f for f in check.check(tree, registry, "null").findings if f.rule == "precondition"]
    assert finding.message.startswith("elsewhere:Open needs Done")
    failure = Failure("a1", "elsewhere:Open failed", "action", facts={"Done": False})
    (_, why), *_ = suggest.suggest(tree, "t.toml", registry, "null", failure)
    assert why.startswith("elsewhere:Open needs Done, which did not hold when it failed")
