"""World files in the null world: `btuf run --world FILE` across invocations and the `btuf world` commands."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from btuf_cli.running import world as worlds
from btuf_cli.plugins.builtin_behaviours import NullWorld
from btuf_cli.cli import run as cli
from btuf_testing import btuf_executable, modules_loaded

NULL = ("--simulator", "null")


def make_tree(tmp_path, *leaves, name="t.toml"):
    """A guided tree: ("c", fact) adds FactHolds, ("a", skill, params) adds an action."""
    path = tmp_path / name
    assert cli(["new", str(path)]) == 0
    for leaf in leaves:
        if leaf[0] == "c":
            assert cli(["add-condition", str(path), "FactHolds", "-p", f"fact={leaf[1]}"]) == 0
        else:
            params = [a for k, v in leaf[2].items() for a in ("-p", f"{k}={v}")]
            assert cli(["add-action", str(path), leaf[1], *params]) == 0
    return path


def run_json(capsys, *args):
    capsys.readouterr()
    code = cli(["run", *map(str, args), "--json"])
    out = capsys.readouterr().out
    return code, json.loads(out) if out else None


@pytest.fixture
def goal_tree(tmp_path):
    return make_tree(tmp_path, ("c", "done"), ("a", "SetFact", {"fact": "done", "ticks": 3}))


def test_a_missing_world_file_is_created_and_the_next_run_continues_it(tmp_path, capsys, goal_tree):
    w = tmp_path / "w.json"
    code, first = run_json(capsys, goal_tree, *NULL, "--world", w)
    assert code == 0 and first["ticks"] == 4
    doc = worlds.decode(w.read_text(), "w")
    assert doc["runs"] == 1 and doc["state"]["facts"] == {"done": True} and doc["simulator"] == "null"
    code, second = run_json(capsys, goal_tree, "--world", w)  # simulator, scene and seed come from the file
    assert code == 0 and second["ticks"] == 1  # the goal holds from the start: the fact was kept
    assert worlds.decode(w.read_text(), "w")["runs"] == 2


def test_two_runs_with_a_world_file_equal_one_repeat_2_run(tmp_path, capsys):
    tree = make_tree(tmp_path, ("a", "SetFact", {"fact": "x", "ticks": 4}), ("a", "Wait", {"ticks": 2}))
    code, repeat = run_json(capsys, tree, *NULL, "--repeat", "2", "--world", tmp_path / "r.json")
    assert code == 0
    separate = [run_json(capsys, tree, *NULL, "--world", tmp_path / "w.json")[1] for _ in range(2)]
    assert (tmp_path / "r.json").read_bytes() == (tmp_path / "w.json").read_bytes()
    assert [r["ticks"] for r in repeat["runs"]] == [r["ticks"] for r in separate] == [7, 7]
    assert [r["sim_time"] for r in repeat["runs"]] == [r["sim_time"] for r in separate]


def _bad_files(tmp_path, goal_tree):
    good = tmp_path / "good.json"
    assert cli(["run", str(goal_tree), *NULL, "--world", str(good)]) == 0
    text = good.read_text()
    doc = json.loads(text)
    tampered = dict(doc, state=dict(doc["state"], facts={"done": False}))
    other = dict(doc, simulator="pybullet")
    return {
        "not-json.json": "hello\n",
        "a-tree.json": goal_tree.read_text(),
        "truncated.json": text[: len(text) // 2],
        "empty.json": "",
        "tampered.json": json.dumps(tampered),
        "format.json": json.dumps(dict(doc, btuf_world=99)),
        "other-sim.json": worlds.encode(other),
    }


def test_bad_world_files_are_exit_2_one_line_and_stay_untouched(tmp_path, capsys, goal_tree):
    before_tree = goal_tree.read_bytes()
    for name, text in _bad_files(tmp_path, goal_tree).items():
        path = tmp_path / name
        path.write_text(text)
        commands = [["run", str(goal_tree), "--world", str(path)], ["world", "set", str(path), "fact.done=true"]]
        if name != "other-sim.json":  # a world of another simulator is fine to look at
            commands.append(["world", "show", str(path)])
        for args in commands:
            capsys.readouterr()
            assert cli(args) == 2, (name, args)
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and err.startswith("btuf: error: "), (name, err)
            assert path.read_text() == text, name
    assert goal_tree.read_bytes() == before_tree


def test_world_is_not_for_episodes_or_jobs(tmp_path, goal_tree):
    assert cli(["run", str(goal_tree), *NULL, "--world", str(tmp_path / "w.json"), "--episodes", "2"]) == 2
    assert cli(["run", str(goal_tree), *NULL, "--world", str(tmp_path / "w.json"), "--jobs", "2"]) == 2
    assert not (tmp_path / "w.json").exists()


def test_options_that_contradict_the_world_file_are_refused(tmp_path, goal_tree):
    w = tmp_path / "w.json"
    assert cli(["run", str(goal_tree), *NULL, "--seed", "4", "--world", str(w)]) == 0
    before = w.read_bytes()
    assert cli(["run", str(goal_tree), "--seed", "5", "--world", str(w)]) == 2
    assert cli(["run", str(goal_tree), "--simulator", "pybullet", "--world", str(w)]) == 2
    assert cli(["run", str(goal_tree), "--seed", "4", "--world", str(w)]) == 0  # agreeing is fine
    assert w.read_bytes() != before


def test_a_run_that_dies_leaves_the_world_file_as_it_was(tmp_path, goal_tree, monkeypatch):
    w = tmp_path / "w.json"
    assert cli(["run", str(goal_tree), *NULL, "--world", str(w)]) == 0
    before = w.read_bytes()

    def broken_step(self):
        raise RuntimeError("the physics engine crashed")

    monkeypatch.setattr(NullWorld, "step", broken_step)
    tree = make_tree(tmp_path, ("a", "Wait", {"ticks": 5}), name="u.toml")
    assert cli(["run", str(tree), "--world", str(w)]) == 3
    assert w.read_bytes() == before


def test_a_simulator_without_save_and_restore_says_so(tmp_path, goal_tree, monkeypatch, capsys):
    monkeypatch.delattr(NullWorld, "save")
    assert cli(["run", str(goal_tree), *NULL, "--world", str(tmp_path / "w.json")]) == 2
    assert "cannot save and restore its world" in capsys.readouterr().err
    assert not (tmp_path / "w.json").exists()


def test_world_new_show_set_in_the_null_world(tmp_path, capsys, goal_tree):
    w = tmp_path / "w.json"
    assert cli(["world", "new", str(w), "--simulator", "null"]) == 0
    assert cli(["world", "new", str(w), "--simulator", "null"]) == 2  # never replaced
    assert cli(["world", "set", str(w), "fact.done=maybe"]) == 2
    assert cli(["world", "set", str(w), "gravity=0"]) == 2
    capsys.readouterr()
    assert cli(["world", "set", str(w), "fact.done=true", "fact.other=false"]) == 0
    assert capsys.readouterr().out == ""  # people get stderr
    assert cli(["world", "show", str(w), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["facts"] == {"done": True, "other": False} and shown["runs"] == 0
    assert cli(["world", "show", str(w)]) == 0
    assert "fact done: holds" in capsys.readouterr().out
    code, data = run_json(capsys, goal_tree, "--world", w)
    assert code == 0 and data["ticks"] == 1  # the operator's change counts in the next run


def test_ctrl_c_saves_the_world_as_the_interrupted_run_left_it(tmp_path):
    tree = make_tree(tmp_path, ("a", "SetFact", {"fact": "started", "ticks": 0}), ("a", "Wait", {"ticks": 10**9}))
    w = tmp_path / "w.json"
    proc = subprocess.Popen([btuf_executable(), "run", str(tree), *NULL, "--timeout", "1e9", "--world", str(w)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(1.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    doc = worlds.decode(w.read_text(), "w")
    assert doc["runs"] == 1 and doc["state"]["facts"] == {"started": True} and doc["state"]["steps"] > 100


def test_world_show_imports_no_simulator(tmp_path, goal_tree):
    w = tmp_path / "w.json"
    assert cli(["run", str(goal_tree), *NULL, "--world", str(w)]) == 0
    proc, loaded, stderr = modules_loaded(["world", "show", w], None, ("py_trees", "pybullet", "numpy", "rich"))
    assert proc.returncode == 0 and loaded == [] and stderr.strip() == "", proc.stderr
    assert proc.stdout.startswith(f"{w}: a null world")


def test_edit_commands_do_not_load_the_world_module(tmp_path):
    code = (
        f"import sys; sys.argv=['btuf', 'new', {str(tmp_path / 'e.toml')!r}]\n"
        "from btuf_cli.cli import main\n"
        "try: main()\n"
        "except SystemExit as exc: assert not exc.code, exc.code\n"
        "print('btuf_cli.running.world' in sys.modules)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout.strip().splitlines()[-1] == "False", proc.stderr


def test_encode_is_canonical_and_decode_checks_the_checksum():
    doc = {"simulator": "null", "scene": None, "scene_sha256": None, "seed": 0, "runs": 1, "time": 0.5,
           "blackboard": {"/x": 1}, "state": {"facts": {}}}
    text = worlds.encode(doc)
    assert worlds.encode(dict(reversed(list(doc.items())))) == text
    assert worlds.decode(text, "w")["state"] == {"facts": {}}
    with pytest.raises(worlds.BtufError, match="damaged"):
        worlds.decode(text.replace('"runs":1', '"runs":2'), "w")


def test_the_scene_fingerprint_refuses_a_changed_scene(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text("a = 1\n")
    doc = {"simulator": "x", "scene": "s", "scene_sha256": worlds.scene_fingerprint(str(scene))}
    worlds.fits(doc, "w", "x", "s", str(scene))
    scene.write_text("a = 2\n")
    with pytest.raises(worlds.BtufError, match="changed since this world was saved"):
        worlds.fits(doc, "w", "x", "s", str(scene))
