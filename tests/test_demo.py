"""`btuf demo` without physics: the key script (format, playback, bad input), the
teleoperation session on a stand-in simulator, `demo show`'s pictures, and bad input
to both commands (exit 2, one line, nothing written)."""

from __future__ import annotations

import math
import re

import pytest

from btuf_cli.errors import BtufError
from btuf_cli.learning import demo, keys, teleop
from btuf_testing import modules_loaded

REACH = "0.2 space\n0.5 w 1.0   # forward\n0.5 a 0.5\n2.0 f 0.3\n3.0 space\n3.1 enter\n"
DOWN = [1.0, 0.0, 0.0, 0.0]


def test_a_key_script_is_played_tick_by_tick():
    script = keys.Script(keys.parse(REACH, "k.keys"))
    ticks = [script.keys(i / 30) for i in range(100)]
    held_w = sum("w" in held for held, _ in ticks)
    assert held_w == 30 and sum("a" in held for held, _ in ticks) == 15
    pressed = [(i, key) for i, (_, keys_) in enumerate(ticks) for key in keys_]
    assert pressed == [(6, "space"), (90, "space"), (93, "enter")]


@pytest.mark.parametrize("text, needle", [
    ("0.1 q 1\n1 enter\n", "k.keys line 1: unknown key 'q'"),
    ("0 space\n0.1 w\n1 enter\n", "k.keys line 2: w moves the hand while held: give its DURATION"),
    ("0 space 2\n1 enter\n", "k.keys line 1: space is pressed, not held"),
    ("1 space\n0.5 w 1\n2 enter\n", "k.keys line 2: time goes back"),
    ("# only a comment\n0 space\n", "never presses enter"),
    ("1 enter\n2 space\n", "k.keys line 2: comes after enter (finish) on line 1"),
    ("soon w 1\n1 enter\n", "k.keys line 1: the time 'soon' is not a number"),
    ("0 w -1\n1 enter\n", "k.keys line 1: the duration '-1' must be a finite number"),
    ("0 w 1 2 3\n", "k.keys line 1: expected TIME KEY [DURATION]"),
    ("nan w 1\n1 enter\n", "line 1: the time 'nan' must be a finite number"),
])
def test_bad_key_scripts_name_the_line(text, needle):
    with pytest.raises(BtufError, match=re.escape(needle)):
        keys.parse(text, "k.keys")


class Sim:
    """A stand-in simulator with the teleoperation hook: the hand moves as jogged."""

    tick_period = 1 / 30

    def __init__(self, keyboard=()):
        self.time, self.hand, self.grip, self.keyboard = 0.0, [0.3, 0.0, 0.8], 0.08, list(keyboard)
        self.texts = []

    def teleop_start(self):
        self.started = True

    def teleop(self, jog, gripper=None):
        self.hand = [v + jog[a] * self.tick_period for v, a in zip(self.hand, "xyz")]
        self.grip = {None: self.grip, "open": 0.08, "close": 0.0}[gripper]

    def teleop_keys(self):
        return self.keyboard.pop(0) if self.keyboard else (set(), [])

    def teleop_text(self, lines, status):
        self.texts.append(status)

    def step(self):
        self.time += self.tick_period

    def demo_bodies(self):
        return {"object": {"position": [0.5, 0.0, 0.65], "orientation": [0, 0, 0, 1]}}

    def demo_sample(self):
        return {"t": self.time, "position": list(self.hand), "orientation": DOWN, "gripper": self.grip, "joints": []}


def test_a_session_records_from_space_to_space_and_a_new_start_discards():
    text = "0 space\n0 w 0.5\n0.6 space\n1 space\n1 c\n1 a 1\n2.5 space\n3 enter\n"
    took = teleop.session(Sim(), keys.Script(keys.parse(text, "k")))
    samples = took["samples"]
    assert len(samples) == 45 and took["bodies"]["object"]["position"] == [0.5, 0.0, 0.65]
    assert samples[0]["t"] == pytest.approx(31 / 30)  # the second recording, from its first tick
    assert samples[-1]["position"][1] == pytest.approx(0.1) and samples[-1]["position"][0] == pytest.approx(0.35)
    assert samples[-1]["gripper"] == 0.0


def test_a_session_reads_the_window_keyboard_and_shows_its_status():
    board = [(set(), []), (set(), ["space"])] + [({"w"}, [])] * 20 + [(set(), ["space"]), (set(), ["enter"])]
    sim = Sim(board)
    took = teleop.session(sim, None)
    assert len(took["samples"]) == 21 and took["samples"][-1]["position"][0] == pytest.approx(0.3 + 20 * 0.1 / 30)
    assert sim.texts[0] == "space: start recording" and sim.texts[1].startswith("RECORDING")
    assert sim.texts[-1].startswith("recorded 21 samples")
    assert len(keys.help_lines()) == len(keys.KEYS)


def test_a_simulator_without_the_hook_is_refused():
    with pytest.raises(BtufError, match="offers no teleoperation .*teleop_keys"):
        teleop.require(type("S", (), {m: (lambda self: None) for m in teleop.NEEDED})(), "null", keyboard=True)


def demo_file(path, n=60):
    rows = []
    for i in range(n):
        s = min(1.0, i / (n - 15))
        m = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        rows.append({"t": i / 30, "position": [0.35 + 0.13 * m, 0.03 * m, 0.85 - 0.2 * m], "orientation": DOWN,
                     "gripper": 0.08, "joints": []})
    bodies = {"object": {"position": [0.48, 0.03, 0.65], "orientation": [0, 0, math.sin(-0.02), math.cos(-0.02)]}}
    path.write_text(demo.dumps({"simulator": "pybullet", "scene": "pick_place", "seed": 0, "bodies": bodies}, rows))
    return path


def test_demo_show_draws_the_same_bytes_and_follows_the_moved_body(tmp_path, btuf):
    from btuf_cli.learning import plot

    demo_file(tmp_path / "d.jsonl")
    btuf("demo", "show", "d.jsonl", "-o", "a.png", check=0)
    data = plot.curves(demo.read(tmp_path / "d.jsonl"))
    png = plot.picture(data, "png", "d.jsonl", None)
    assert png == (tmp_path / "a.png").read_bytes() and png[:8] == b"\x89PNG\r\n\x1a\n"
    svg = plot.picture(data, "svg", "d.jsonl", None)
    assert svg == plot.picture(data, "svg", "d.jsonl", None) and b"<dc:date>" not in svg
    end = data["demo"][1][-1]
    assert math.dist(data["reproduction"][1][-1], end) < 0.005  # reproduces the demonstration
    moved = data["generalisation"][1][-1]
    assert moved[0] - end[0] > 0.02 and end[1] - moved[1] > 0.04  # and follows the moved body


@pytest.mark.parametrize("args, needle", [
    (["demo", "record", "d.jsonl", "--keys", "bad.keys"], "bad.keys line 2: unknown key 'p'"),
    (["demo", "record", "d.jsonl", "--keys", "missing.keys"], "no such key script"),
    (["demo", "record", "d.jsonl", "--keys", "good.keys", "--scene", "no_such_scene"], "no_such_scene"),
    (["demo", "record", "good.keys", "--keys", "good.keys"], "is the key script itself"),
    (["demo", "record", "d.jsonl", "--keys", "good.keys", "--simulator", "nosim"], "nosim"),
    (["demo", "show", "empty.jsonl", "-o", "p.png"], "the demonstration is empty"),
    (["demo", "show", "shown.jsonl", "-o", "p.pdf"], "write a .png or .svg"),
    (["demo", "show", "shown.jsonl", "-o", "shown.jsonl"], "write a .png or .svg"),
    (["demo", "show", "shown.jsonl", "--skill", "none.toml", "-o", "p.png"], "no such learned-skill file"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, btuf, args, needle):
    (tmp_path / "bad.keys").write_text("0 space\n0.5 p\n1 enter\n")
    (tmp_path / "good.keys").write_text(REACH)
    (tmp_path / "empty.jsonl").write_text("")
    demo_file(tmp_path / "shown.jsonl")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    proc = btuf(*args)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("btuf: error:") and proc.stderr.count("\n") == 1 and needle in proc.stderr
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


@pytest.mark.parametrize("args, needle", [
    (["d.jsonl", "--world", "w.json", "--vary", "obstacle.probability=0"], "--world cannot be combined with --vary"),
    (["d.jsonl", "--world", "w.json", "--seed", "3"], "w.json: a world of seed 0, not 3 (leave out --seed)"),
    (["d.jsonl", "--world", "w.json", "--scene", "pick_place"], "a world of scene 'pick_place_obstacle', not 'pick_place'"),
    (["d.jsonl", "--world", "w.json", "--simulator", "null"], "w.json: a world of simulator 'pybullet', not 'null'"),
    (["d.jsonl", "--world", "missing.json"], "--world missing.json: no such world file"),
    (["w.json", "--world", "w.json"], "w.json: is the world file itself"),
    (["d.jsonl", "--scene", "pick_place_obstacle", "--vary", "obstacle.probability=0..1"], "a range draws a value"),
    (["d.jsonl", "--scene", "pick_place_obstacle", "--vary", "obstacle.probability=2"], "2 is out of range [0, 1]"),
    (["d.jsonl", "--scene", "pick_place_obstacle", "--vary", "nope=1"], "unknown scene field 'nope'"),
    (["d.jsonl", "--scene", "pick_place_obstacle", "--vary", "obstacle.probability"], "expected PATH=VALUE"),
    (["d.jsonl", "--scene", "pick_place_obstacle", "--vary", "obstacle.probability=0,1"], "several values make a grid"),
])
def test_demo_record_refuses_a_bad_world_or_variation_and_keeps_the_world(tmp_path, btuf, args, needle):
    btuf("world", "new", "w.json", "--scene", "pick_place_obstacle", check=0)
    (tmp_path / "good.keys").write_text(REACH)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    proc = btuf("demo", "record", *args, "--keys", "good.keys")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("btuf: error:") and proc.stderr.count("\n") == 1 and needle in proc.stderr
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_demo_commands_refuse_bad_input_without_heavy_imports(tmp_path):
    (tmp_path / "bad.keys").write_text("0 jump\n")
    heavy = ("numpy", "scipy", "movement_primitives", "pybullet", "py_trees", "matplotlib")
    proc, loaded, _ = modules_loaded(["demo", "record", "d.jsonl", "--keys", "bad.keys"], tmp_path, heavy)
    assert proc.returncode == 2 and loaded == [], proc.stderr
    proc, loaded, _ = modules_loaded(["new", "t.toml"], tmp_path, heavy)
    assert proc.returncode == 0 and loaded == [], proc.stderr
