"""`btuf run` through Typer's CliRunner (null world) and a few subprocess runs of the installed `btuf`."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from btuf_cli.document import edits, store
from btuf_cli.cli import app

runner = CliRunner()
NULL = ("--simulator", "null")


def btuf(*args):
    return runner.invoke(app, [str(a) for a in args])


def make_tree(tmp_path, name="t.toml", conditions=(), actions=()):
    """A guided tree built with the editing commands: conditions are facts, actions (skill, params)."""
    path = tmp_path / name
    assert btuf("new", path).exit_code == 0
    for fact in conditions:
        assert btuf("add-condition", path, "FactHolds", "-p", f"fact={fact}").exit_code == 0
    for skill, params in actions:
        args = [a for k, v in params.items() for a in ("-p", f"{k}={v}")]
        assert btuf("add-action", path, skill, *args).exit_code == 0
    return path


@pytest.fixture
def good(tmp_path):
    return make_tree(tmp_path, conditions=["done"], actions=[("SetFact", {"fact": "done", "ticks": 3})])


@pytest.fixture
def bad(tmp_path):
    return make_tree(tmp_path, "bad.toml", conditions=["done"], actions=[("Wait", {"ticks": 2, "result": "FAILURE"})])


def run_json(*args):
    result = btuf("run", *args, "--json")
    return result, json.loads(result.stdout)


def test_success_exit_0_and_json_keys(good):
    result, data = run_json(good, *NULL)
    assert result.exit_code == 0, result.stderr
    assert {"result", "ticks", "sim_time", "wall_time", "failed_node", "reason", "suggestions"} <= set(data)
    assert data["result"] == "SUCCESS" and data["ticks"] == 4 and data["failed_node"] is None
    assert abs(data["sim_time"] - 0.1) < 1e-6
    assert "SUCCESS" in result.stderr  # the summary is for people, on stderr


def test_failure_exit_1_names_the_node(bad):
    result, data = run_json(bad, *NULL)
    assert result.exit_code == 1
    assert data["result"] == "FAILURE" and data["failed_node"] == "a1"
    assert "scripted failure" in data["reason"]
    assert "a1" in result.stderr and "scripted failure" in result.stderr


def test_running_never_changes_the_tree_and_counts_the_run(good, bad):
    for tree, code in ((good, 0), (bad, 1)):
        before = tree.read_bytes()
        assert btuf("run", tree, *NULL).exit_code == code
        assert btuf("run", tree, *NULL, "--repeat", "2", "--trace", tree.with_suffix(".jsonl")).exit_code == code
        assert tree.read_bytes() == before
    stats = json.loads(btuf("stats", good, "--json").stdout)
    assert stats["rc"] == 2
    log = btuf("log", bad).stdout
    assert "run\tFAILURE" in log


def test_trace_lines(good, tmp_path):
    trace = tmp_path / "trace.jsonl"
    assert btuf("run", good, *NULL, "--trace", trace).exit_code == 0
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    assert lines[0] == {"tick": 1, "time": 0.0, "node": "c1", "old": "INVALID", "new": "FAILURE",
                        "message": "done does not hold"}
    *changes, check = lines
    for line in changes:
        assert set(line) == {"tick", "time", "node", "old", "new", "message"}
    assert changes[-1]["node"] == "R0" and changes[-1]["new"] == "SUCCESS" and changes[-1]["tick"] == 4
    # The final goal check comes last, at the last tick: c1 ticked once more against the world.
    assert check == {"tick": 4, "time": 0.1, "node": "c1", "old": "FAILURE", "new": "SUCCESS", "message": "done holds",
                     "check": "goal"}


def test_repeat_runs_in_the_same_world(tmp_path):
    # The fact set by the first run still holds in the second: the world is not reset.
    tree = make_tree(tmp_path, conditions=["done"], actions=[("SetFact", {"fact": "done", "ticks": 3})])
    result, data = run_json(tree, *NULL, "--repeat", "3")
    assert result.exit_code == 0
    assert data["repeat"] == 3 and data["successes"] == 3
    assert [r["ticks"] for r in data["runs"]] == [4, 1, 1]
    assert [r["run"] for r in data["runs"]] == [0, 1, 2]


def test_repeat_failure_reports_the_first_failed_run(bad):
    result, data = run_json(bad, *NULL, "--repeat", "2")
    assert result.exit_code == 1 and data["successes"] == 0 and len(data["runs"]) == 2
    assert data["failed_node"] == "a1"


def test_episodes_and_jobs_give_the_same_results(good, tmp_path):
    t1, t2 = tmp_path / "j1.jsonl", tmp_path / "j2.jsonl"
    r1, one = run_json(good, *NULL, "--episodes", "4", "--seed", "7", "--trace", t1)
    r2, two = run_json(good, *NULL, "--episodes", "4", "--seed", "7", "--jobs", "2", "--trace", t2)
    assert r1.exit_code == r2.exit_code == 0, r2.stderr
    assert one["episodes"] == 4 and one["successes"] == 4 and one["success_rate"] == 1.0
    assert [r["seed"] for r in one["runs"]] == [7, 8, 9, 10]

    def strip(data):
        data = dict(data)
        data.pop("wall_time")
        data["runs"] = [{k: v for k, v in r.items() if k != "wall_time"} for r in data["runs"]]
        return data

    assert strip(one) == strip(two)
    assert t1.read_text() == t2.read_text()
    assert {json.loads(line)["episode"] for line in t1.read_text().splitlines()} == {0, 1, 2, 3}
    assert "4 of 4 episodes succeeded" in r1.stderr


def test_episodes_failure_rate_and_exit_1(bad):
    result, data = run_json(bad, *NULL, "--episodes", "3")
    assert result.exit_code == 1
    assert data["successes"] == 0 and data["success_rate"] == 0.0 and data["failed_node"] == "a1"


def test_max_ticks_fails_the_run(tmp_path):
    tree = make_tree(tmp_path, actions=[("Wait", {"ticks": 1000})])
    result, data = run_json(tree, *NULL, "--max-ticks", "10")
    assert result.exit_code == 1
    assert data["ticks"] == 10 and data["stopped"] == "max-ticks" and data["failed_node"] == "a1"
    assert "--max-ticks 10" in data["reason"]


def test_timeout_is_simulated_seconds(tmp_path):
    tree = make_tree(tmp_path, actions=[("Wait", {"ticks": 100000})])
    result, data = run_json(tree, *NULL, "--timeout", "1")
    assert result.exit_code == 1 and data["stopped"] == "timeout" and data["ticks"] == 30


def test_raising_skill(tmp_path):
    tree = make_tree(tmp_path, actions=[("Raise", {"message": "gripper on fire"})])
    result, data = run_json(tree, *NULL)
    assert result.exit_code == 1
    assert data["failed_node"] == "a1" and "RuntimeError: gripper on fire" in data["reason"]
    assert data["errors"] == [{"node": "a1", "message": "RuntimeError: gripper on fire"}]
    assert "Traceback" not in result.stderr
    debug = runner.invoke(app, ["--debug", "run", str(tree), *NULL])
    assert debug.exit_code == 1 and "Traceback" in debug.stderr


def test_unknown_skill_in_tree_is_exit_2(tmp_path):
    tree = make_tree(tmp_path, actions=[("Wait", {})])
    tree.write_text(tree.read_text().replace('name = "Wait"', 'name = "Teleport"'))
    before = tree.read_bytes()
    result = btuf("run", tree, *NULL)
    assert result.exit_code == 2
    assert "node a1 uses skill 'Teleport', which no installed plugin provides (was it uninstalled?" in result.stderr
    assert tree.read_bytes() == before


def test_bad_input_exit_2(good, tmp_path):
    assert btuf("run", good, "--simulator", "nosuch").exit_code == 2
    result = btuf("run", good, "--simulator", "nosuch")
    assert "unknown simulator 'nosuch'" in result.stderr
    result = btuf("run", good, *NULL, "--scene", "nowhere")
    assert result.exit_code == 2 and "unknown scene 'nowhere'" in result.stderr
    assert btuf("run", tmp_path / "missing.toml", *NULL).exit_code == 2
    assert btuf("run", good, *NULL, "--repeat", "0").exit_code == 2
    assert btuf("run", good, *NULL, "--repeat", "2", "--episodes", "2").exit_code == 2


def test_default_simulator_is_pybullet(good, monkeypatch):
    from btuf_cli.plugins import registry as plugins

    real = plugins.load_registry

    def without_pybullet(no_plugins=None):
        registry = real(no_plugins)
        registry.entries["simulators"].pop("pybullet", None)
        return registry

    monkeypatch.setattr(plugins, "load_registry", without_pybullet)
    result = btuf("run", good)
    assert result.exit_code == 2 and "unknown simulator 'pybullet'" in result.stderr


def test_snapshot_without_support_warns(good, tmp_path):
    result = btuf("run", good, *NULL, "--snapshot", tmp_path / "pics")
    assert result.exit_code == 0 and "cannot take snapshots" in result.stderr


def test_snapshots_are_taken(good, tmp_path, monkeypatch):
    from btuf_cli.plugins import builtin_behaviours

    def snapshot(self, path):
        with open(path, "wb") as handle:
            handle.write(b"PNG")

    monkeypatch.setattr(builtin_behaviours.NullWorld, "snapshot", snapshot, raising=False)
    bad = make_tree(tmp_path, "b.toml", actions=[("Wait", {"result": "FAILURE"})])
    assert btuf("run", good, *NULL, "--snapshot", tmp_path / "ok").exit_code == 0
    assert sorted(p.name for p in (tmp_path / "ok").iterdir()) == ["end.png", "start.png"]
    assert btuf("run", bad, *NULL, "--snapshot", tmp_path / "ko").exit_code == 1
    assert sorted(p.name for p in (tmp_path / "ko").iterdir()) == ["end.png", "failure.png", "start.png"]


def test_snapshots_replace_links_planted_in_the_folder_and_write_through_none(good, tmp_path, monkeypatch):
    import os

    from btuf_cli.plugins import builtin_behaviours

    def snapshot(self, path):
        with open(path, "wb") as handle:
            handle.write(b"PNG")

    monkeypatch.setattr(builtin_behaviours.NullWorld, "snapshot", snapshot, raising=False)
    before = good.read_bytes()
    shots = tmp_path / "shots"
    shots.mkdir()
    (shots / "start.png").symlink_to(good)
    os.link(good, shots / "end.png")
    assert btuf("run", good, *NULL, "--snapshot", shots).exit_code == 0
    assert good.read_bytes() == before
    assert [(shots / n).read_bytes() for n in ("start.png", "end.png")] == [b"PNG", b"PNG"]
    assert not (shots / "start.png").is_symlink() and sorted(p.name for p in shots.iterdir()) == ["end.png", "start.png"]


def test_suggestions_for_a_failed_condition_and_action(tmp_path, monkeypatch):
    from btuf_cli.plugins import registry as plugins

    from test_engine import with_fake_skills

    real = plugins.load_registry
    monkeypatch.setattr(plugins, "load_registry", lambda no_plugins=None: with_fake_skills(real(no_plugins)))
    # A goal with no actions: suggest the skill that achieves it.
    path = tmp_path / "goal.toml"
    tree = edits.new_guided("goal")
    tree, _ = edits.add_leaf(tree, "condition", "Reached")
    path.write_text(store.dumps(tree))
    result, data = run_json(path, *NULL)
    assert result.exit_code == 1 and data["failed_node"] == "c1"
    assert data["suggestions"] == [f"btuf add-action {path} Reach"]
    assert f"btuf add-action {path} Reach" in result.stderr
    # An action whose requirement does not hold: run the skill that achieves it first, or chain.
    tree, _ = edits.add_leaf(tree, "action", "SetFact", {"fact": "Blocked", "ticks": 0})
    tree, _ = edits.add_leaf(tree, "action", "Reach")
    path.write_text(store.dumps(tree))
    before = path.read_bytes()
    result, data = run_json(path, *NULL)
    assert data["failed_node"] == "a2"
    assert f"btuf add-action {path} FreeArm --at 1" in data["suggestions"]
    assert f"btuf chain {path} --replace a2 --condition Reached --action FreeArm --action Reach" in data["suggestions"]
    assert len(data["hints"]) == len(data["suggestions"])
    assert path.read_bytes() == before


def test_live_view_renders_statuses(good):
    from rich.console import Console

    from btuf_cli.running import compile as compiler
    from btuf_cli.plugins.builtin_behaviours import NullWorld
    from btuf_cli.commands.live import render
    from btuf_cli.plugins.registry import load_registry

    tree = store.load(good)
    world = NullWorld()
    compiled = compiler.build(compiler.plan(tree, load_registry(True), "null"), world)
    for _ in range(2):
        compiled.root.tick_once()
        world.step()
    console = Console(width=100, record=True, force_terminal=True, color_system="standard")
    console.print(render(compiled, ticks=2))
    styled = console.export_text(styles=True)
    assert "FactHolds? fact=done" in styled and "tick 2" in styled
    assert "\x1b[31m✗ FactHolds? fact=done" in styled  # red: the check failed
    assert "\x1b[34m▶ SetFact fact=done ticks=3" in styled  # blue: running
    assert "\x1b[2m· Idler (reset)" in styled  # dim: not ticked


def test_live_view_reads_without_colours_and_tells_halted_from_never_ticked(good):
    """NO_COLOR: the symbols alone say what succeeded, failed, runs, was halted, never ran."""
    from py_trees.common import Status
    from rich.console import Console

    from btuf_cli.commands.live import render
    from btuf_cli.plugins.builtin_behaviours import NullWorld
    from btuf_cli.plugins.registry import load_registry
    from btuf_cli.running import compile as compiler

    tree = store.load(good)
    compiled = compiler.build(compiler.plan(tree, load_registry(True), "null"), NullWorld())
    of = {node.name: compiled.behaviour_of[node.id] for node in tree.nodes.values() if node.is_leaf}
    statuses = {of["FactHolds"]: Status.FAILURE, of["SetFact"]: Status.INVALID}  # SetFact ran, then was halted
    console = Console(width=100, record=True, no_color=True, force_terminal=True)
    console.print(render(compiled, ticks=5, statuses=statuses))
    text = console.export_text()
    assert "✗ FactHolds? fact=done" in text and "◌ SetFact fact=done ticks=3" in text
    assert "· Idler (reset)" in text and "\x1b[3" not in console.export_text(styles=True)


# --- the installed command in a subprocess ---------------------------------------------


def test_editing_commands_do_not_import_py_trees():
    code = "import btuf_cli.cli, sys; print('py_trees' in sys.modules, 'pybullet' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False False"


def test_installed_btuf_run_exit_codes(btuf, good, bad):
    ok = btuf("run", good, *NULL, "--json")
    assert ok.returncode == 0 and json.loads(ok.stdout)["result"] == "SUCCESS"
    ko = btuf("run", bad, *NULL)
    assert ko.returncode == 1 and ko.stdout == ""
    assert btuf("run", good, "--simulator", "nosuch").returncode == 2


def test_simulator_that_dies_exits_3(tmp_path, btuf):
    plugin = tmp_path / "dying_world.py"
    plugin.write_text(
        "from btuf_cli.plugins.builtin_behaviours import NullWorld\n"
        "class Dying(NullWorld):\n"
        "    def step(self):\n"
        "        raise OSError('physics server died')\n"
    )
    tree = make_tree(tmp_path, actions=[("Wait", {"ticks": 5})])
    env = {"PYTHONPATH": str(tmp_path), "BTUF_TEST_NULL_FACTORY": "1"}
    code = (
        "import sys; from btuf_cli.plugins import registry as plugins; real = plugins.load_registry\n"
        "def patched(no_plugins=None):\n"
        "    r = real(no_plugins); e = r.entries['simulators']['null'][0]\n"
        "    import dataclasses; from btuf_cli.api import Simulator\n"
        "    e.record = Simulator('null', '', 'dying_world:Dying'); return r\n"
        "plugins.load_registry = patched\n"
        "from btuf_cli.cli import main; sys.argv = ['btuf', 'run', sys.argv[1], '--simulator', 'null']; main()\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(tree)], capture_output=True, text=True,
                          env={**os.environ, **env})
    assert proc.returncode == 3, proc.stderr
    assert "physics server died" in proc.stderr and proc.stderr.count("\n") == 1


def test_ctrl_c_stops_cleanly_and_flushes_the_trace(tmp_path):
    tree = make_tree(tmp_path, actions=[("Wait", {"ticks": 10**9})])
    trace = tmp_path / "trace.jsonl"
    proc = subprocess.Popen(
        [str(Path(sys.executable).with_name("btuf")), "run", str(tree), *NULL, "--timeout", "1e9", "--trace", str(trace), "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        time.sleep(1.5)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    data = json.loads(out)
    assert data["stopped"] == "interrupted" and data["result"] == "FAILURE"
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    assert lines[-1]["new"] == "INVALID"  # the running tree was stopped
    assert tree.read_text().startswith("# A btuf behaviour tree")


def test_ctrl_c_with_jobs_stops_every_worker(tmp_path):
    tree = make_tree(tmp_path, actions=[("Wait", {"ticks": 10**9})])
    proc = subprocess.Popen(
        [str(Path(sys.executable).with_name("btuf")), "run", str(tree), *NULL, "--timeout", "1e9",
         "--episodes", "4", "--jobs", "2", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )
    try:
        time.sleep(3)
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        out, err = proc.communicate(timeout=30)
    finally:  # never leave endless workers behind, even when the assertion below fails
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    data = json.loads(out)
    assert data["interrupted"] is True and data["result"] == "FAILURE"
    assert all(r["stopped"] == "interrupted" for r in data["runs"])


def test_a_video_needs_a_simulator_that_takes_pictures(tmp_path):
    from btuf_testing import run_btuf

    tree = tmp_path / "t.toml"
    assert run_btuf("new", tree, "--free")[0] == 0
    assert run_btuf("add-action", tree, "Wait", "--in", "R0")[0] == 0
    code, out, err = run_btuf("run", tree, "--simulator", "null", "--video", tmp_path / "v.mp4")
    assert code == 2 and "cannot take pictures" in err and err.count("\n") == 1
    assert not (tmp_path / "v.mp4").exists() and not list(tmp_path.glob(".v.mp4*"))


def test_a_video_is_encoded_under_no_name_a_planted_link_could_take(tmp_path, monkeypatch):
    """The encoder writes by name: a link planted where it writes would be written through."""
    import types

    from btuf_cli.running.video import Video

    imageio = pytest.importorskip("imageio.v2")

    def get_writer(path, **_):
        return types.SimpleNamespace(append_data=lambda frame: None,
                                     close=lambda: open(path, "wb").write(b"VIDEO"))

    monkeypatch.setattr(imageio, "get_writer", get_writer)
    tree = tmp_path / "t.toml"
    tree.write_text("mine\n")
    for planted in (".v.mp4.partial.mp4", ".v.gif.partial.gif"):
        (tmp_path / planted).symlink_to(tree)
    for name in ("v.mp4", "v.gif"):
        Video(types.SimpleNamespace(time=0.0), tmp_path / name, 10.0, "wide").close()
        assert (tmp_path / name).read_bytes() == b"VIDEO"
    assert tree.read_text() == "mine\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".v.gif.partial.gif", ".v.mp4.partial.mp4", "t.toml",
                                                          "v.gif", "v.mp4"]
