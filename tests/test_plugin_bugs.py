"""What btuf does with a broken plugin: its bugs are reported where the author looks
(the run's `errors`, `--debug`, `btuf plugins`), and nothing else suffers."""

from __future__ import annotations

import json
import os
import subprocess
import textwrap
import types

import py_trees
import pytest
from py_trees.common import Status
from typer.testing import CliRunner

from btuf_cli.document import edits, store
from btuf_cli.api import Condition, Simulator, Skill, hookimpl
from btuf_cli.cli import app
from btuf_cli.plugins.registry import load_registry
from btuf_testing import btuf_executable
from test_plugins import GOOD, make_dist

runner = CliRunner()
NULL = ("--simulator", "null")


class Spinning(py_trees.behaviour.Behaviour):
    """A condition that answers RUNNING: a plugin bug."""

    def __init__(self, world):
        super().__init__("Spinning")

    def update(self):
        return Status.RUNNING


class Forgetful(py_trees.behaviour.Behaviour):
    """An action whose update forgets to return its status."""

    def __init__(self, world):
        super().__init__("Forgetful")

    def update(self):
        self.feedback_message = "done"


def exploding(world):
    raise ValueError("the factory exploded")


BUGGY = types.ModuleType("buggy")
BUGGY.btuf_register_skills = hookimpl(lambda register: [
    register(Skill("Forgetful", "Returns None.", Forgetful, simulators=("null",), requires=("Awake",),
                   achieves=("Remembered",), violates=("Calm",))),
    register(Skill("Exploding", "Its factory raises.", exploding, simulators=("null",))),
])
BUGGY.btuf_register_conditions = hookimpl(lambda register: register(
    Condition("Spinning", "Answers RUNNING.", Spinning, simulators=("null",))))


@pytest.fixture(autouse=True)
def buggy(monkeypatch):
    from btuf_cli.plugins import registry as plugins

    def with_buggy(no_plugins=None, extra=()):
        return load_registry(True, extra=[("buggy", BUGGY)])

    monkeypatch.setattr(plugins, "load_registry", with_buggy)


def btuf(*args):
    return runner.invoke(app, [str(a) for a in args])


def free_tree(tmp_path, *leaves):
    tree = edits.new_free("t", "sequence")
    for kind, name in leaves:
        tree, _ = edits.add_leaf(tree, kind, name, into="R0")
    path = tmp_path / "t.toml"
    path.write_text(store.dumps(tree))
    return path


def test_a_condition_that_answers_running_fails_at_once_as_a_plugin_error(tmp_path):
    path = free_tree(tmp_path, ("condition", "Spinning"), ("action", "Wait"))
    result = btuf("run", path, *NULL, "--json")
    data = json.loads(result.stdout)
    assert result.exit_code == 1
    assert data["ticks"] == 1 and data["stopped"] is None  # not a 600-second spin
    assert data["failed_node"] == "c1" and "returned RUNNING" in data["reason"]
    assert data["errors"] == [{"node": "c1", "message": "returned RUNNING, but a condition must return SUCCESS or "
                                                       "FAILURE in one tick (a plugin bug)"}]
    assert data["suggestions"] == [f"btuf --debug run {path} --simulator null --seed 0"]  # the run, again


def test_a_behaviour_that_returns_no_status_is_listed_with_the_debug_hint(tmp_path):
    path = free_tree(tmp_path, ("action", "Forgetful"))
    result = btuf("run", path, *NULL, "--json")
    data = json.loads(result.stdout)
    assert result.exit_code == 1
    assert data["errors"] == [{"node": "a1", "message": "returned None, not a py_trees status (a plugin bug)"}]
    assert data["reason"] == "Forgetful returned None, not a py_trees status (a plugin bug)"
    assert data["suggestions"] == [f"btuf --debug run {path} --simulator null --seed 0"]  # the run, again
    debug = btuf("--debug", "run", path, *NULL)
    assert "test_plugin_bugs.Forgetful.update() returned None" in debug.stderr
    assert "test_plugin_bugs.py" in debug.stderr  # where the plugin's update is


def test_debug_prints_the_traceback_of_a_factory_that_raises(tmp_path):
    path = free_tree(tmp_path, ("action", "Exploding"))
    plain = btuf("run", path, *NULL)
    assert plain.exit_code == 3 and "the factory exploded" in plain.stderr
    assert "Traceback" not in plain.stderr and plain.stderr.count("\n") == 1
    for run in (lambda: btuf("--debug", "run", path, *NULL),
                lambda: runner.invoke(app, ["run", str(path), *NULL], env={"BTUF_DEBUG": "1"})):
        debug = run()
        assert debug.exit_code == 3
        assert "Traceback (most recent call last)" in debug.stderr
        assert 'in exploding\n    raise ValueError("the factory exploded")' in debug.stderr
        assert debug.stderr.rstrip().splitlines()[-1].startswith("btuf: error: node a1")


def test_sim_option_reaches_the_simulators_factory(tmp_path):
    path = free_tree(tmp_path, ("action", "Wait"))
    data = json.loads(btuf("run", path, *NULL, "--sim-option", "tick_period=0.5", "--json").stdout)
    assert data["ticks"] == 2 and data["sim_time"] == 0.5
    for option, needle in (("bogus=1", "unknown option(s) bogus"), ("tick_period=-1", "tick_period must be"),
                           ("nokey", "--sim-option 'nokey': expected key=value")):
        bad = btuf("run", path, *NULL, "--sim-option", option)
        assert bad.exit_code == 2 and needle in bad.stderr and bad.stderr.count("\n") == 1, bad.stderr


def test_plugins_json_flags_a_simulator_without_idler():
    lonely = types.ModuleType("lonely")
    lonely.btuf_register_simulators = hookimpl(lambda register: register(Simulator("lonely", "No Idler.", "x:y")))
    from btuf_cli.commands import view

    items = {i["name"]: i for i in view.plugins_json(load_registry(True, extra=[("lonely", lonely)]))}
    assert items["lonely"]["incomplete"] == ["simulator 'lonely' has no Idler skill"]
    assert items["builtin"]["incomplete"] == []


def test_human_skills_show_their_facts():
    listing = btuf("skills").stdout
    assert "requires Awake; achieves Remembered; violates Calm" in listing


# --- real entry points, in subprocesses -------------------------------------------

CLOSING = '''
import os
from btuf_cli.api import Simulator, Skill, hookimpl
from btuf_cli.plugins.builtin_behaviours import NullWorld

class ClosingWorld(NullWorld):
    """Leaves a file per process when it starts and when it is closed."""
    def __init__(self, gui=False):
        super().__init__(gui)
        self.mark("open")
    def mark(self, what):
        with open(os.path.join(os.environ["MARKS"], f"{what}-{os.getpid()}"), "a") as f:
            f.write("x")
    def close(self):
        self.mark("closed")

def explode(world):
    raise RuntimeError("no behaviour today")

@hookimpl
def btuf_register_simulators(register):
    register(Simulator("closing", "A world that records its close().", ClosingWorld))

@hookimpl
def btuf_register_skills(register):
    register(Skill("Idler", "Rest.", "btuf_cli.plugins.builtin_behaviours:Idler", simulators=("closing",)))
    register(Skill("Explode", "Its factory raises.", explode, simulators=("closing",)))
'''


@pytest.fixture
def site(tmp_path):
    folder = tmp_path / "site"
    folder.mkdir()
    return folder


def run_installed(site, *args, env=None):
    full = dict(os.environ, PYTHONPATH=str(site), **(env or {}))
    return subprocess.run([btuf_executable(), *map(str, args)], capture_output=True, text=True, env=full,
                          cwd=site.parent, timeout=120)


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_the_simulator_is_closed_once_per_process_on_success_and_on_error(site, jobs):
    make_dist(site, "closing_plugin", CLOSING)
    marks = site.parent / f"marks-{jobs}"
    marks.mkdir()
    tree = site.parent / "t.toml"
    assert run_installed(site, "new", tree, "--free").returncode == 0  # an empty sequence: succeeds
    ok = run_installed(site, "run", tree, "--simulator", "closing", "--episodes", "4", "--jobs", jobs,
                       env={"MARKS": str(marks)})
    assert ok.returncode == 0, ok.stderr
    assert run_installed(site, "add-action", tree, "Explode", "--in", "R0").returncode == 0
    broken = run_installed(site, "run", tree, "--simulator", "closing", "--episodes", "4", "--jobs", jobs,
                           env={"MARKS": str(marks)})
    assert broken.returncode == 3 and "no behaviour today" in broken.stderr, broken.stderr
    opened = sorted(p.name.split("-")[1] for p in marks.glob("open-*"))
    closed = sorted(p.name.split("-")[1] for p in marks.glob("closed-*"))
    assert opened and closed == opened
    assert all(p.read_text() == "x" for p in marks.glob("closed-*"))  # once per world


BROKEN_HOOK = "from btuf_cli.api import hookimpl\n@hookimpl\ndef btuf_register_skills(register):\n    raise ValueError('hook exploded')\n"


def test_chain_warns_about_a_broken_plugin_once(site):
    make_dist(site, "broken_plugin", BROKEN_HOOK)
    make_dist(site, "good_plugin", GOOD)
    tree = site.parent / "t.toml"
    assert run_installed(site, "new", tree).returncode == 0
    chained = run_installed(site, "chain", tree, "--condition", "Waved", "--action", "Wave", "--action", "Wave")
    assert chained.returncode == 0, chained.stderr
    assert chained.stderr.count("broken_plugin") == 1, chained.stderr


def test_trace_hooks_show_what_each_hook_registered(site):
    make_dist(site, "good_plugin", GOOD)
    traced = run_installed(site, "plugins", env={"BTUF_TRACE_HOOKS": "1"})
    assert "registered skill Wave (good_plugin:nothing; for null)" in traced.stderr
    assert "registered condition Waved (good_plugin:nothing; for null)" in traced.stderr
