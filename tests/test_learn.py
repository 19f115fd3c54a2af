"""`btuf learn` on demonstrations written by hand (tests/learnkit.py): segmentation,
explanation, the learned tree, adapting, and bad input. No physics: the facts timeline is
given; tests/test_learn_pybullet.py learns from recorded ones."""

from __future__ import annotations

import json

import pytest

from btuf_testing import run_btuf
from learnkit import HOME, PICK_INSPECT_PLACE, PUSH, G, I, L, O, P, R, write

from btuf_cli.learning import demo as demofile
from btuf_cli.treelearning import segments

PHASE2 = ["FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper", "LiftObjectFromTableWithArm",
          "InspectObjectWhileLiftedFromTable", "PlaceObjectOnTable"]


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _tree(path) -> dict:
    import tomllib

    return tomllib.loads(path.read_text())


def _actions(doc, seq="S1") -> list:
    return [doc["nodes"][c]["name"] for c in doc["nodes"][seq]["children"]]


def _learn(*args):
    code, out, err = run_btuf("learn", *args)
    assert code == 0, err
    return out, err


# --- segmentation -------------------------------------------------------------------


def _facts_demo(path, runs):
    """A demonstration whose only content is the facts: runs of (seconds, facts)."""
    return write(path, [(s, f, HOME, HOME, 0.08) for s, f in runs])


def test_a_flicker_shorter_than_min_hold_is_no_change(here):
    shown = demofile.read(_facts_demo(here / "d.jsonl", [(1, {O}), (0.1, {O, R}), (1, {O}), (0.5, {O, R})]))
    cuts = segments.changes(segments.smoothed(shown))
    assert [(c.made_true, c.made_false) for c in cuts] == [(frozenset({R}), frozenset())]
    assert shown.samples[cuts[0].index].t == pytest.approx(2.1, abs=0.04)


def test_a_change_that_lasts_is_kept_and_so_is_the_end(here):
    shown = demofile.read(_facts_demo(here / "d.jsonl", [(1, {O}), (0.5, {O, R}), (1, {O}), (0.05, {O, G})]))
    cuts = segments.changes(segments.smoothed(shown))
    assert [sorted(c.made_true) for c in cuts] == [[R], [], [G]]


# --- one demonstration ----------------------------------------------------------------


def test_one_demonstration_gives_the_phase2_tree(here):
    write(here / "pip.jsonl", PICK_INSPECT_PLACE)
    _out, err = _learn("t.toml", "pip.jsonl", "--explain")
    doc = _tree(here / "t.toml")
    assert doc["structure"] == "guided"
    assert _actions(doc) == PHASE2  # FreeArm chained in: pick_place starts with the arm under the table
    assert [doc["nodes"][c]["name"] for c in doc["nodes"]["F0"]["children"][:-1]] == [P]
    assert len(doc["nodes"]) == 13  # TBTN: at most the thesis's phase-2 trees' 13.8
    lift = next(n for n in doc["nodes"].values() if n["name"] == "LiftObjectFromTableWithArm")
    assert lift["params"] == {"height": 0.2}  # the hand rose 20 cm from the grasp
    place = next(n for n in doc["nodes"].values() if n["name"] == "PlaceObjectOnTable")
    assert "params" not in place  # put down where it was picked: the defaults
    assert "→ PlaceObjectOnTable" in err and "also fits PlaceObjectFurtherAwayOnTable" in err
    assert "checked by the goal fallback: ObjectPlacedOnTable" in err


def test_the_history_starts_with_one_creation_naming_the_demonstrations(here):
    path = write(here / "pip.jsonl", PICK_INSPECT_PLACE)
    _learn("t.toml", "pip.jsonl")
    entries = [json.loads(line) for line in (here / ".t.toml.history").read_text().splitlines()]
    assert [e["op"] for e in entries] == ["new"]
    assert entries[0]["demos"] == [{"file": "pip.jsonl", "sha256": demofile.read(path).sha256}]
    code, out, _ = run_btuf("stats", "t.toml", "--json")
    assert code == 0 and json.loads(out)["ac"] == 1 and json.loads(out)["tbtn"] == 13
    code, _, err = run_btuf("undo", "t.toml")
    assert code == 2 and "nothing to undo" in err  # as after `btuf new`
    code, out, _ = run_btuf("log", "t.toml")
    assert "btuf learn t.toml pip.jsonl" in out


def test_learning_is_deterministic(here):
    write(here / "pip.jsonl", PICK_INSPECT_PLACE)
    _learn("a.toml", "pip.jsonl", "--name", "t")
    _learn("b.toml", "pip.jsonl", "--name", "t")
    assert (here / "a.toml").read_bytes() == (here / "b.toml").read_bytes()


def test_json_gives_the_segmentation_to_scripts(here):
    write(here / "pip.jsonl", PICK_INSPECT_PLACE)
    out, _ = _learn("t.toml", "pip.jsonl", "--json")
    data = json.loads(out)
    segs = data["demos"][0]["segments"]
    assert [s["skill"] for s in segs] == PHASE2[1:]
    assert segs[0]["made_true"] == [R] and segs[0]["from"] == 0.0
    assert segs[-1]["made_false"] == [G, L, R] and segs[-1]["alternatives"][0]["skill"] == "PlaceObjectOnTable" \
        or segs[-1]["alternatives"][0]["skill"] == "PlaceObjectFurtherAwayOnTable"
    assert data["goal"] == [I, P] and data["goal_conditions"] == [P]
    assert [p["skill"] for p in data["plan"]] == PHASE2


def test_a_given_goal_cuts_the_plan_after_it(here):
    write(here / "pip.jsonl", PICK_INSPECT_PLACE)
    _learn("t.toml", "pip.jsonl", "--goal", "ObjectLiftedFromTable?")
    doc = _tree(here / "t.toml")
    assert _actions(doc) == PHASE2[:4]
    assert doc["nodes"]["c1"]["name"] == L


def test_check_passes_the_learned_tree(here):
    write(here / "pip.jsonl", PICK_INSPECT_PLACE)
    _learn("t.toml", "pip.jsonl")
    code, _out, err = run_btuf("check", "t.toml", "--scene", "pick_place")
    assert code == 0, err


# --- several demonstrations -----------------------------------------------------------


def test_an_action_only_some_demonstrations_show_becomes_a_chained_branch(here):
    write(here / "plain.jsonl", PICK_INSPECT_PLACE)
    write(here / "pushed.jsonl", PUSH + [(s, f | {O}, a, b, g) for s, f, a, b, g in PICK_INSPECT_PLACE[1:]])
    _learn("t.toml", "plain.jsonl", "pushed.jsonl", "--explain")
    doc = _tree(here / "t.toml")
    nodes = doc["nodes"]
    assert _actions(doc)[:1] == ["FreeArmFromUnderneathTable"]
    chain = nodes[doc["nodes"]["S1"]["children"][1]]
    assert chain["role"] == "chained" and chain["name"] == O
    assert [nodes[c]["name"] for c in nodes[chain["children"][1]]["children"]] == ["RemoveObstacleWithGripper"]
    assert _actions(doc)[2:] == PHASE2[1:]  # the chain before the reach, which requires ObstacleRemoved
    assert len(nodes) == 17  # the thesis's phase-3 trees


# --- adapting -------------------------------------------------------------------------


def test_adapt_adds_exactly_the_chain_the_tree_lacks(here):
    write(here / "pip.jsonl", PICK_INSPECT_PLACE)
    write(here / "push.jsonl", PUSH, scene="pick_place_obstacle")
    _learn("t.toml", "pip.jsonl", "--scene", "pick_place")
    before = (here / "t.toml").read_bytes()
    code, out, err = run_btuf("learn", "t.toml", "push.jsonl", "--adapt", "--scene", "pick_place_obstacle")
    assert code == 0, err
    created = out.split()
    assert created == ["bc1", "c2", "bs1", "a7"]
    doc = _tree(here / "t.toml")
    assert doc["nodes"]["S1"]["children"][1] == "bc1" and doc["nodes"]["a7"]["name"] == "RemoveObstacleWithGripper"
    entries = [json.loads(line) for line in (here / ".t.toml.history").read_text().splitlines()]
    assert [e["op"] for e in entries] == ["new", "edit"]
    assert run_btuf("undo", "t.toml")[0] == 0
    assert (here / "t.toml").read_bytes() == before
    code, out, err = run_btuf("learn", "t.toml", "pip.jsonl", "--adapt")
    assert code == 0 and out == "" and (here / "t.toml").read_bytes() == before  # nothing lacking


# --- bad input --------------------------------------------------------------------------


def _refused(here, *args, says: str):
    code, out, err = run_btuf("learn", *args)
    assert code == 2, err
    assert err.startswith("btuf: error: ") and err.count("\n") == 1 and says in err, err
    assert out == ""


def test_bad_input_writes_nothing(here):
    write(here / "pip.jsonl", PICK_INSPECT_PLACE)
    write(here / "other.jsonl", PICK_INSPECT_PLACE, scene="pick_place_obstacle")
    (here / "cut.jsonl").write_bytes((here / "pip.jsonl").read_bytes()[:-20])
    _facts_demo(here / "still.jsonl", [(2, {O})])
    (here / "notree.toml").write_text("hello = 1\n")
    _refused(here, "t.toml", "cut.jsonl", says="truncated")
    _refused(here, "t.toml", "still.jsonl", says="no fact changes")
    _refused(here, "t.toml", "pip.jsonl", "other.jsonl", says="different scenes")
    write(here / "null.jsonl", PICK_INSPECT_PLACE, simulator="null")
    _refused(here, "t.toml", "pip.jsonl", "null.jsonl", says="different simulators")
    _learn("t.toml", "pip.jsonl")
    code, out, _ = run_btuf("learn", "t.toml", "pip.jsonl", "--json")
    assert code == 2 and out == ""  # the tree exists: nothing learned, nothing printed
    (here / "t.toml").unlink()
    for leftover in (".t.toml.history", ".t.toml.lock", "null.jsonl"):
        (here / leftover).unlink()
    _refused(here, "t.toml", "pip.jsonl", "--goal", "ArmBlockedByTable", says="no demonstration makes it hold")
    _refused(here, "t.toml", "pip.jsonl", "--goal", "ObjectPlaced", says="unknown condition")
    _refused(here, "t.toml", "pip.jsonl", "--scene", "pick_place_obstacle", says="recorded in scene pick_place")
    _refused(here, "t.toml", "pip.jsonl", "pip.jsonl", "--adapt", says="t.toml")
    before = (here / "notree.toml").read_bytes()
    _refused(here, "notree.toml", "pip.jsonl", "--adapt", says="notree.toml")
    _refused(here, "pip.jsonl", "pip.jsonl", "--force", says="pip.jsonl")
    assert (here / "notree.toml").read_bytes() == before
    assert sorted(p.name for p in here.iterdir()) == ["cut.jsonl", "notree.toml", "other.jsonl", "pip.jsonl",
                                                      "still.jsonl"]


def test_a_segment_no_skill_explains_names_the_flag(here):
    # grasped without reaching first: GraspObjectWithGripper requires ObjectReachedWithArm
    phases = [p for p in PICK_INSPECT_PLACE if R not in p[1] or G in p[1]]
    phases = [(s, f - {R}, a, b, g) for s, f, a, b, g in phases]
    write(here / "grab.jsonl", phases)
    _refused(here, "t.toml", "grab.jsonl", says="--teach-missing")
    code, _out, err = run_btuf("learn", "t.toml", "grab.jsonl")
    assert "ObjectGraspedWithGripper" in err and "requires ObjectReachedWithArm, which did not hold" in err


def test_teach_missing_writes_a_skill_and_the_tree_uses_it(here):
    phases = [(s, f - {R}, a, b, g) for s, f, a, b, g in PICK_INSPECT_PLACE if R not in f or G in f]
    write(here / "grab.jsonl", phases)
    _out, err = _learn("t.toml", "grab.jsonl", "--teach-missing", "--explain")
    skill = here / "skills" / "TaughtObjectGraspedWithGripper.toml"
    assert skill.exists(), err
    import tomllib

    taught = tomllib.loads(skill.read_text())
    assert taught["achieves"] == [G] and "!ArmBlockedByTable" in taught["requires"] and O in taught["requires"]
    doc = _tree(here / "t.toml")
    assert _actions(doc) == ["FreeArmFromUnderneathTable", "TaughtObjectGraspedWithGripper"] + PHASE2[3:]
    assert doc["nodes"]["a2"]["plugin"] == "learned"
    first = (skill.read_bytes(), (here / "t.toml").read_bytes())
    (here / "t.toml").unlink()
    (here / ".t.toml.history").unlink()
    _learn("t.toml", "grab.jsonl", "--teach-missing")  # the taught skill explains it now
    assert (skill.read_bytes(), (here / "t.toml").read_bytes()) == first


def test_a_taught_skill_goes_beside_the_tree_and_is_found_from_anywhere(here):
    phases = [(s, f - {R}, a, b, g) for s, f, a, b, g in PICK_INSPECT_PLACE if R not in f or G in f]
    write(here / "grab.jsonl", phases)
    (here / "out").mkdir()
    _learn("out/t.toml", "grab.jsonl", "--teach-missing")
    assert (here / "out" / "skills" / "TaughtObjectGraspedWithGripper.toml").exists()
    assert not (here / "skills").exists()
    code, _out, err = run_btuf("check", "out/t.toml", "--scene", "pick_place")
    assert code == 0, err  # the tree's skill is found beside it
