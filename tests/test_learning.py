"""Teaching by demonstration without physics: the demonstration format, bad input,
fitting (deterministic, reproduces and generalises), learned-skill files in the registry."""

from __future__ import annotations

import json
import math
import subprocess

import pytest

from btuf_cli.errors import BtufError
from btuf_cli.learning import demo, frames, skillfile
from btuf_testing import btuf_executable, modules_loaded

OBJECT = {"position": [0.48, 0.02, 0.65], "orientation": [0.0, 0.0, math.sin(0.1), math.cos(0.1)]}
DOWN = [1.0, 0.0, 0.0, 0.0]  # the hand pointing down


def reach_samples(n=90, start=(0.35, 0.0, 0.85), goal=(0.48, 0.02, 0.65), gripper=0.08):
    """A smooth (minimum-jerk) reach from ``start`` to ``goal``, then a short rest."""
    rows = []
    for i in range(n):
        s = min(1.0, i / (n - 20))
        m = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        pos = [a + m * (b - a) for a, b in zip(start, goal)]
        rows.append({"t": 2.0 + i / 30, "position": pos, "orientation": DOWN, "gripper": gripper,
                     "joints": [0.0] * 7})
    return rows


def demo_text(rows=None, bodies=None):
    header = {"simulator": "pybullet", "scene": "pick_place", "seed": 0, "bodies": bodies or {"object": OBJECT}}
    return demo.dumps(header, reach_samples() if rows is None else rows)


def test_demo_round_trip_and_fingerprint(tmp_path):
    text = demo_text()
    parsed = demo.parse(text.encode(), "d.jsonl")
    assert len(parsed.samples) == 90 and parsed.header["scene"] == "pick_place"
    assert parsed.bodies["object"]["position"] == OBJECT["position"]
    assert parsed.samples[0].gripper == 0.08 and len(parsed.samples[0].joints) == 7
    assert len(parsed.sha256) == 64 and demo.parse(text.encode(), "x").sha256 == parsed.sha256


@pytest.mark.parametrize("text, needle", [
    ("", "is empty"),
    (demo_text()[:-40], "truncated"),
    (demo_text(reach_samples()[:5]), "too few samples (5"),
    (demo_text([dict(r, t=1.0) for r in reach_samples()]), "time does not increase"),
    ('{"format": "something"}\n', "must be the header"),
    (demo_text().replace('"orientation":[1.0,0.0,0.0,0.0]', '"orientation":[2.0,0.0,0.0,0.0]', 1), "no unit quaternion"),
    (demo_text().replace('"gripper":0.08,', '', 3).replace('"position":', '"place":', 1), "line 1: bodies.object: no field 'position'"),
])
def test_bad_demonstrations_are_refused_naming_why(text, needle):
    with pytest.raises(BtufError, match=None) as info:
        demo.parse(text.encode(), "d.jsonl")
    assert needle in str(info.value) and str(info.value).startswith("d.jsonl")


def _edited(number, pattern, value):
    """demo_text() with ``pattern`` on line ``number`` replaced by ``value`` (once)."""
    import re

    lines = demo_text().split("\n")
    lines[number - 1] = re.sub(pattern, lambda _: value, lines[number - 1], count=1)
    return "\n".join(lines)


@pytest.mark.parametrize("text, needle", [
    (_edited(4, r'"t":[^,]+', '"t":' + "9" * 5000), "d.jsonl line 4: t: not a finite number"),
    (_edited(4, r'"t":[^,]+', '"t":NaN'), "d.jsonl line 4: t: not a finite number"),
    (_edited(4, r'"t":[^,]+', '"t":Infinity'), "d.jsonl line 4: t: not a finite number"),
    (_edited(4, r'"t":[^,]+', '"t":1e999'), "d.jsonl line 4: t: not a finite number"),
    (_edited(4, r'"gripper":[^,]+', '"gripper":-' + "9" * 5000), "d.jsonl line 4: gripper: not a finite number"),
    (_edited(4, r'"position":\[[^,]+', '"position":[NaN'), "d.jsonl line 4: position[0]: not a finite number"),
    (_edited(4, r'"joints":\[[^]]*\]', '"joints":' + "[" * 100000 + "]" * 100000), "d.jsonl line 4: nested too deeply"),
    (_edited(4, r'"t":', '"velocity":[0,0,0],"t":'), "d.jsonl line 4: unknown field 'velocity'"),
    (_edited(4, r'"t":[^,]+,', ''), "d.jsonl line 4: no field 't'"),
    (_edited(1, r'"seed":0', '"seed":1.5'), "d.jsonl line 1: seed: 1.5 is not a whole number"),
    (_edited(1, r'"seed":0', '"seed":' + "9" * 5000), "d.jsonl line 1: seed: not a finite number"),
    (_edited(1, r'"simulator":"pybullet"', '"simulator":[1]'), "d.jsonl line 1: simulator: [1] is not a string"),
    (_edited(1, r'"version":1', '"version":true'), "d.jsonl: demonstration format version True"),
    (_edited(1, r'"position":\[[^,]+', '"position":[Infinity'),
     "d.jsonl line 1: bodies.object.position[0]: not a finite number"),
    (_edited(1, r'"bodies":', '"bodies":' + '{"a":' * 50000 + "1" + "}" * 50000 + ',"x":'), "d.jsonl line 1: nested too deeply"),
])
def test_a_demonstration_is_checked_field_by_field(text, needle):
    """Numbers of 5000 digits, NaN, Infinity, 1e999, deep nesting, fields of the wrong type
    or unknown: one BtufError naming the file, the line and the field."""
    with pytest.raises(BtufError) as info:
        demo.parse(text.encode(), "d.jsonl")
    assert str(info.value).startswith(needle) and "\n" not in str(info.value), str(info.value)


def test_frames_round_trip():
    pos, orn = frames.into(OBJECT, [0.5, 0.1, 0.7], DOWN)
    back_pos, back_orn = frames.out_of(OBJECT, pos, orn)
    assert all(abs(a - b) < 1e-12 for a, b in zip(back_pos, [0.5, 0.1, 0.7]))
    assert all(abs(a - b) < 1e-12 for a, b in zip(back_orn, DOWN))
    assert abs(frames.yaw(OBJECT["orientation"]) - 0.2) < 1e-12


def _fit(frame="object", rows=None):
    from btuf_cli.learning.teach import fit

    return fit("Reach", [demo.parse(demo_text(rows).encode(), "d.jsonl")], frame, achieves=["ObjectReachedWithArm"])


def test_fit_reproduces_the_demonstration_and_follows_the_object():
    from btuf_cli.learning.primitive import Stepper, wxyz

    doc = _fit("object")
    mp = doc["primitive"]
    assert mp["kind"] == "cartesian-dmp" and len(mp["weights"]) == 6 * mp["n_weights_per_dim"]
    assert abs(mp["execution_time"] - 89 / 30) < 1e-6
    assert doc["gripper"]["events"] == [{"t": 0.0, "action": "open"}]
    rows = reach_samples()
    # Reproduction in the object's frame, from the demonstration's own start.
    path = Stepper(mp, 1 / 30, mp["start"]).rollout(extra=1.0)
    shown = [frames.into(OBJECT, r["position"], r["orientation"])[0] for r in rows]
    worst = max(min(math.dist(p[:3], q) for p in path) for q in shown)
    assert worst < 0.01, worst
    assert math.dist(path[-1][:3], [0, 0, 0]) < 0.003  # ends on the object
    # From another start the primitive still ends on the object: the goal is the object's pose.
    other = Stepper(mp, 1 / 30, [-0.2, 0.1, 0.25] + wxyz(DOWN)).rollout(extra=1.0)
    assert math.dist(other[-1][:3], [0, 0, 0]) < 0.003


def test_world_frame_keeps_the_demonstrated_goal():
    doc = _fit("world")
    assert doc["frame"] == "world" and "body" not in doc
    assert math.dist(doc["primitive"]["goal"][:3], [0.48, 0.02, 0.65]) < 1e-6


def test_gripper_events_from_a_closing_hand():
    rows = reach_samples()
    for r in rows[60:]:
        r["gripper"] = 0.0
    assert _fit(rows=rows)["gripper"]["events"] == [{"t": 0.0, "action": "open"}, {"t": 2.0, "action": "close"}]


@pytest.fixture
def demos(tmp_path):
    (tmp_path / "d.jsonl").write_text(demo_text())
    return tmp_path


def btuf(cwd, *args, env=None):
    import os

    return subprocess.run([btuf_executable(), *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          env=dict(os.environ, **(env or {})))


def test_teach_is_deterministic_and_registers_the_skill(demos):
    first = btuf(demos, "teach", "Reach", "d.jsonl", "--achieves", "ObjectReachedWithArm")
    assert first.returncode == 0, first.stderr
    assert first.stdout == "skills/Reach.toml\n"
    data = (demos / "skills" / "Reach.toml").read_bytes()
    again = btuf(demos, "teach", "Reach", "d.jsonl", "--achieves", "ObjectReachedWithArm")
    assert again.returncode == 0 and (demos / "skills" / "Reach.toml").read_bytes() == data
    doc = skillfile.read(demos / "skills" / "Reach.toml")
    assert doc["demos"][0]["sha256"] == demo.read(demos / "d.jsonl").sha256
    listed = json.loads(btuf(demos, "skills", "--json").stdout)
    reach = [s for s in listed["actions"] if s["name"] == "Reach"]
    assert reach and reach[0]["plugin"] == "learned" and "Learned from demonstration" in reach[0]["description"]
    assert reach[0]["achieves"] == ["ObjectReachedWithArm"]
    assert btuf(demos, "new", "t.toml").returncode == 0
    assert btuf(demos, "add-action", "t.toml", "Reach").stdout == "a1\n"
    assert btuf(demos, "chain", "t.toml", "--condition", "ObjectReachedWithArm", "--action", "Reach").returncode == 0


def test_skills_path_folders_are_read(demos, tmp_path_factory):
    elsewhere = tmp_path_factory.mktemp("lib")
    assert btuf(demos, "teach", "Far", "d.jsonl", "-o", elsewhere / "Far.toml").returncode == 0
    assert btuf(demos, "new", "t.toml").returncode == 0
    assert btuf(demos, "add-action", "t.toml", "Far").returncode == 2  # not on the path yet
    added = btuf(demos, "add-action", "t.toml", "Far", env={"BTUF_SKILLS_PATH": str(elsewhere)})
    assert added.returncode == 0 and added.stdout == "a1\n"


@pytest.mark.parametrize("args, needle", [
    (["teach", "Reach", "empty.jsonl"], "is empty"),
    (["teach", "Reach", "cut.jsonl"], "truncated"),
    (["teach", "Reach", "few.jsonl"], "too few samples"),
    (["teach", "Reach", "still.jsonl"], "time does not increase"),
    (["teach", "Reach", "d.jsonl", "--frame", "table"], "unknown frame"),
    (["teach", "ReachObjectWithArm", "d.jsonl"], "installed already"),
    (["teach", "ObjectReachedWithArm", "d.jsonl"], "name of a condition"),
    (["teach", "Reach", "d.jsonl", "--achieves", "not a fact"], "not a fact name"),
    (["teach", "Reach", "missing.jsonl"], "no such demonstration"),
    (["teach", "Reach", "d.jsonl", "-o", "r.txt"], "ends in .toml"),
    (["teach", "Reach", "huge.jsonl"], "huge.jsonl line 4: t: not a finite number"),
    (["teach", "Reach", "deep.jsonl"], "deep.jsonl line 4: nested too deeply"),
    (["teach", "Reach", "named.jsonl"], "named.jsonl line 1: simulator: [1] is not a string"),
    (["demo", "show", "deep.jsonl", "-o", "d.png"], "deep.jsonl line 4: nested too deeply"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(demos, args, needle):
    (demos / "empty.jsonl").write_text("")
    (demos / "cut.jsonl").write_text(demo_text()[:-30])
    (demos / "few.jsonl").write_text(demo_text(reach_samples()[:4]))
    (demos / "still.jsonl").write_text(demo_text([dict(r, t=5.0) for r in reach_samples()]))
    (demos / "huge.jsonl").write_text(_edited(4, r'"t":[^,]+', '"t":' + "9" * 5000))
    (demos / "deep.jsonl").write_text(_edited(4, r'"joints":\[[^]]*\]', '"joints":' + "[" * 100000 + "]" * 100000))
    (demos / "named.jsonl").write_text(_edited(1, r'"simulator":"pybullet"', '"simulator":[1]'))
    before = sorted(p.name for p in demos.rglob("*"))
    proc = btuf(demos, *args)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("btuf: error:") and proc.stderr.count("\n") == 1 and needle in proc.stderr
    assert sorted(p.name for p in demos.rglob("*")) == before


def test_a_name_learned_in_another_file_clashes(demos):
    assert btuf(demos, "teach", "Reach", "d.jsonl").returncode == 0
    proc = btuf(demos, "teach", "Reach", "d.jsonl", "-o", "other.toml")
    assert proc.returncode == 2 and "learned already in" in proc.stderr and not (demos / "other.toml").exists()


def test_a_malformed_skill_file_never_breaks_other_commands(demos):
    assert btuf(demos, "teach", "Reach", "d.jsonl").returncode == 0
    good = (demos / "skills" / "Reach.toml").read_text()
    (demos / "skills" / "Bad.toml").write_text(good.replace('name = "Reach"', 'name = "Bad"')
                                               .replace('frame = "object"', 'frame = "table"'))
    (demos / "skills" / "Broken.toml").write_text("this is [ not toml")
    (demos / "skills" / "Deep.toml").write_text("x = " + "[" * 100000 + "]" * 100000 + "\n")
    (demos / "skills" / "Huge.toml").write_text("x = " + "9" * 5000 + "\n")
    assert btuf(demos, "new", "t.toml").returncode == 0
    before = (demos / "t.toml").read_bytes()
    proc = btuf(demos, "add-action", "t.toml", "Bad")
    assert proc.returncode == 2 and "unknown skill 'Bad'" in proc.stderr
    assert "Bad.toml: field frame" in proc.stderr and "Broken.toml: not valid TOML" in proc.stderr
    assert "Deep.toml: not valid TOML: nested too deeply" in proc.stderr
    assert "Huge.toml: not valid TOML: a number of too many digits" in proc.stderr
    assert (demos / "t.toml").read_bytes() == before
    assert btuf(demos, "add-action", "t.toml", "Reach").stdout == "a1\n"  # the good one still works
    assert btuf(demos, "skills").returncode == 0


def test_skill_file_checks_name_the_field():
    doc = _fit()
    for key, value, needle in (("primitive", {"kind": "x"}, "primitive.kind"), ("name", "no name", "field name"),
                               ("requires", [3], "field requires"), ("version", 9, "field version")):
        with pytest.raises(BtufError, match=needle):
            skillfile.check(dict(doc, **{key: value}), "s.toml")
    bad = dict(doc, primitive=dict(doc["primitive"], weights=[0.0]))
    with pytest.raises(BtufError, match="s.toml: field primitive.weights must be a list of 120"):
        skillfile.check(bad, "s.toml")


def test_editing_with_learned_skills_imports_nothing_heavy(demos):
    assert btuf(demos, "teach", "Reach", "d.jsonl").returncode == 0
    assert btuf(demos, "new", "t.toml").returncode == 0
    heavy = ("numpy", "scipy", "movement_primitives", "pytransform3d", "py_trees", "pybullet", "matplotlib")
    for argv in (["add-action", "t.toml", "Reach"], ["skills"]):
        proc, loaded, _ = modules_loaded(argv, demos, heavy)
        assert loaded == [], (argv, proc.stderr)
