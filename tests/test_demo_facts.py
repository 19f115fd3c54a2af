"""The facts timeline of a demonstration: its place in the demonstration file, recorded by
`demo record` and `run --record-demo` (the root: the whole task), added by `demo facts`
replaying a demonstration recorded elsewhere, and drawn by `demo show`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from btuf_cli.errors import BtufError
from btuf_cli.learning import demo, timeline
from btuf_testing import build_phase2, run_btuf

ROOT = Path(__file__).resolve().parent.parent
KEYS = ROOT / "examples" / "pick_inspect_place.keys"
CONDITIONS = ["Held", "Placed"]


def demo_text(facts=None, conditions=CONDITIONS, n=12) -> str:
    rows = [{"t": i / 30, "position": [0.4, 0.0, 0.8], "orientation": [1.0, 0.0, 0.0, 0.0], "gripper": 0.08,
             "joints": [0.0] * 7, "facts": (facts or (lambda i: ["Held"] if 3 <= i < 8 else []))(i)}
            for i in range(n)]
    header = {"simulator": "pybullet", "scene": "pick_place", "seed": 0}
    if conditions is not None:
        header["conditions"] = conditions
    return demo.dumps(header, rows)


def test_the_timeline_reads_back_and_gives_the_spans_a_condition_held():
    shown = demo.parse(demo_text().encode(), "d.jsonl")
    assert shown.conditions == ("Held", "Placed")
    assert shown.samples[3].facts == frozenset({"Held"}) and shown.samples[0].facts == frozenset()
    assert timeline.rows(shown) == [("Held", [(pytest.approx(0.1), pytest.approx(8 / 30))]), ("Placed", [])]


def test_a_demonstration_without_a_timeline_still_reads():
    shown = demo.parse(demo_text(conditions=None).encode(), "d.jsonl")
    assert shown.conditions == () and shown.samples[0].facts is None
    assert '"facts"' not in demo_text(conditions=None)  # written without them, as before


@pytest.mark.parametrize("change, message", [
    (lambda h, r: r.update(facts=["Lifted"]), "facts names 'Lifted', which header.conditions does not list"),
    (lambda h, r: r.pop("facts"), "a sample needs its facts"),
    (lambda h, r: r.update(facts="Held"), "a sample needs its facts"),
    (lambda h, r: h.update(conditions="Held"), "header.conditions must be a list of condition names"),
    (lambda h, r: h.update(conditions=["Held", "Held"]), "names a condition twice"),
    (lambda h, r: h.pop("conditions"), "facts without header.conditions"),
    (lambda h, r: r.update(facts=["Held", "Held"]), "facts names a condition twice"),
    (lambda h, r: r.update(facts=["Held"] * 10**5), "facts names 100000 conditions; header.conditions lists 2"),
    (lambda h, r: h.update(conditions=[f"C{i}" for i in range(257)]), "names 257 conditions \\(at most 256\\)"),
    (lambda h, r: h.update(conditions=["Held\x1b[2J"]), "header.conditions must be a list of condition names"),
])
def test_a_damaged_timeline_is_refused_naming_the_line(change, message):
    lines = [json.loads(line) for line in demo_text().splitlines()]
    change(lines[0], lines[4])
    data = "\n".join(json.dumps(line) for line in lines) + "\n"
    with pytest.raises(BtufError, match=message):
        demo.parse(data.encode(), "d.jsonl")


def test_the_world_facts_and_the_varied_fields_read_back():
    lines = [json.loads(line) for line in demo_text().splitlines()]
    lines[0].update(world_facts=["Placed"], vary={"obstacle.probability": 0, "object.mass": 0.25})
    shown = demo.parse(("\n".join(json.dumps(line) for line in lines) + "\n").encode(), "d.jsonl")
    assert shown.world_facts == frozenset({"Placed"}) and shown.samples[0].facts == frozenset()
    assert shown.vary == {"obstacle.probability": 0.0, "object.mass": 0.25}
    older = demo.parse(demo_text().encode(), "d.jsonl")  # written before either field
    assert older.world_facts is None and older.vary == {}
    text = demo.dumps({"conditions": CONDITIONS, "world_facts": ["Placed", "Held"]}, [])
    assert '"world_facts":["Held","Placed"]' in text  # sorted, as conditions and facts are


@pytest.mark.parametrize("change, message", [
    (lambda h, rows: h.update(world_facts="Held"), "header.world_facts must be a list of the header's conditions"),
    (lambda h, rows: h.update(world_facts=[1]), "header.world_facts must be a list of the header's conditions"),
    (lambda h, rows: h.update(world_facts=["Lifted"]), "world_facts names 'Lifted', which header.conditions does not"),
    (lambda h, rows: h.update(world_facts=["Held", "Held"]), "header.world_facts names a condition twice"),
    (lambda h, rows: h.update(world_facts=["Held"] * 10**5), "world_facts names 100000 conditions; header.conditions"),
    (lambda h, rows: [h.pop("conditions"), h.update(world_facts=[])] + [r.pop("facts") for r in rows],
     "header.world_facts without header.conditions"),
    (lambda h, rows: h.update(vary=[["obstacle.probability", 0]]), "vary must be a table of at most 64 scene fields"),
    (lambda h, rows: h.update(vary={f"f{i}": 0 for i in range(65)}), "vary must be a table of at most 64"),
    (lambda h, rows: h.update(vary={"obstacle probability": 0}), "vary: 'obstacle probability' is no scene field"),
    (lambda h, rows: h.update(vary={"obstacle.probability": "0"}), "vary.obstacle.probability: '0' is not a number"),
    (lambda h, rows: h.update(vary={"obstacle.probability": True}), "vary.obstacle.probability: True is not a number"),
    (lambda h, rows: h.update(vary={"obstacle.probability": float("nan")}), "vary.obstacle.probability: not a finite"),
])
def test_bad_world_facts_or_varied_fields_are_refused_naming_the_field(tmp_path, change, message):
    lines = [json.loads(line) for line in demo_text().splitlines()]
    change(lines[0], lines[1:])
    data = "\n".join(json.dumps(line) for line in lines) + "\n"
    with pytest.raises(BtufError, match=message):
        demo.parse(data.encode(), "d.jsonl")
    (tmp_path / "d.jsonl").write_text(data)
    code, out, err = run_btuf("demo", "show", tmp_path / "d.jsonl", "-o", tmp_path / "d.png")
    assert code == 2 and out == "" and err.startswith("btuf: error:") and err.count("\n") == 1, err
    assert not (tmp_path / "d.png").exists()


def test_demo_facts_refuses_bad_input_in_one_line(tmp_path):
    (tmp_path / "bad.jsonl").write_text('{"format": "btuf-demo", "version": 1}\n{"t": 0, "posi')
    good = tmp_path / "good.jsonl"
    good.write_text(demo_text(conditions=None))
    before = good.read_bytes()
    (tmp_path / "read-only.jsonl").write_bytes(before)
    (tmp_path / "read-only.jsonl").chmod(0o444)
    assert run_btuf("world", "new", tmp_path / "w.json", "--scene", "pick_place")[0] == 0
    world = (tmp_path / "w.json").read_bytes()
    for args, message in (
        (["demo", "facts", good, "--world", tmp_path / "w.json", "--seed", "5"], "a world of seed 0, not 5"),
        (["demo", "facts", good, "--world", tmp_path / "w.json", "--scene", "pick_place_obstacle"],
         "a world of scene 'pick_place', not 'pick_place_obstacle'"),
        (["demo", "facts", tmp_path / "bad.jsonl"], "truncated"),
        (["demo", "facts", tmp_path / "missing.jsonl"], "missing.jsonl"),
        (["demo", "facts", good, "--scene", "no_such_scene"], "no_such_scene"),
        (["demo", "facts", good, "--world", tmp_path / "none.json"], "no such world file"),
        (["demo", "facts", tmp_path / "read-only.jsonl"], "read-only.jsonl is read-only"),
    ):
        code, out, err = run_btuf(*args)
        assert code == 2, (args, err)
        assert err.count("\n") == 1 and err.startswith("btuf: error:") and message in err, err
        assert out == ""
    assert good.read_bytes() == before == (tmp_path / "read-only.jsonl").read_bytes()
    assert (tmp_path / "w.json").read_bytes() == world


def changes(samples) -> list:
    """The sequence of fact sets a timeline passes through."""
    out = []
    for s in samples:
        facts = sorted(s["facts"] if isinstance(s, dict) else s.facts)
        if not out or out[-1] != facts:
            out.append(facts)
    return out


@pytest.mark.slow
def test_recorded_then_replayed_demonstrations_give_the_same_facts(tmp_path):
    """`demo record` writes the timeline; `demo facts` on the same motion recorded without it
    (from its joints, and from its hand poses alone) measures the same sequence of facts."""
    code, _, err = run_btuf("demo", "record", tmp_path / "pip.jsonl", "--scene", "pick_place", "--seed", "0",
                            "--keys", KEYS)
    assert code == 0, err
    recorded = demo.read(tmp_path / "pip.jsonl")
    assert "ObjectPlacedOnTable" in recorded.conditions and len(recorded.conditions) == 7
    assert "ArmBlockedByTable" in recorded.world_facts and "ArmBlockedByTable" not in recorded.samples[0].facts
    shown = changes(recorded.samples)
    assert shown[0] == ["ObstacleRemoved"]
    assert shown[-1] == ["ObjectInspectedWhileLiftedFromTable", "ObjectPlacedOnTable", "ObstacleRemoved"]
    lines = [json.loads(line) for line in (tmp_path / "pip.jsonl").read_text().splitlines()]
    del lines[0]["conditions"], lines[0]["world_facts"]  # as if recorded elsewhere: no timeline
    for row in lines[1:]:
        del row["facts"]
    (tmp_path / "bare.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    for row in lines[1:]:
        row["joints"] = []
    (tmp_path / "poses.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    for name in ("bare", "poses"):
        code, out, err = run_btuf("demo", "facts", tmp_path / f"{name}.jsonl", "--scene", "pick_place")
        assert code == 0, err
        assert out.strip() == str(tmp_path / f"{name}.jsonl")
        replayed = demo.read(tmp_path / f"{name}.jsonl")
        assert changes(replayed.samples) == shown, name
        # measured after the reset, before the replay put the arm at the first sample
        assert replayed.world_facts == {"ArmBlockedByTable", "ObstacleRemoved"}, name
        assert replayed.header["scene"] == "pick_place" and "facts measured by btuf demo facts" in \
            replayed.header["source"]


@pytest.mark.slow
def test_the_root_records_the_whole_run_as_one_demonstration(tmp_path):
    def btuf(folder, *args):
        code, _, err = run_btuf(*args[:1], folder / args[1], *args[2:])
        assert code == 0, (args, err)

    build_phase2(btuf, tmp_path)
    code, out, err = run_btuf("run", tmp_path / "p2.toml", "--scene", "pick_place", "--seed", "0",
                              "--record-demo", f"R0={tmp_path / 'task.jsonl'}", "--json")
    assert code == 0, err
    ticks = json.loads(out)["ticks"]
    task = demo.read(tmp_path / "task.jsonl")
    assert len(task.samples) == ticks and "R0" in task.header["source"]
    assert task.world_facts == {"ArmBlockedByTable", "ObstacleRemoved"}  # before the first tick
    facts = changes(task.samples)
    assert facts[0] == ["ArmBlockedByTable", "ObstacleRemoved"]
    assert facts[-1] == ["ObjectInspectedWhileLiftedFromTable", "ObjectPlacedOnTable", "ObstacleRemoved"]
    code, _, err = run_btuf("run", tmp_path / "p2.toml", "--record-demo", f"S9={tmp_path / 'x.jsonl'}")
    assert code == 2 and "not the root R0" in err and not (tmp_path / "x.jsonl").exists()


def test_demo_show_draws_the_timeline_under_the_motion():
    from btuf_cli.learning import plot

    shown = demo.parse(demo_text(n=40).encode(), "d.jsonl")
    data = {"demo": ([s.t for s in shown.samples], [list(s.position) for s in shown.samples])}
    for key in ("reproduction", "generalisation"):
        data[key] = data["demo"]
    data.update(body=None, bodies=(None, None), frame="world", name="Shown", timeline=timeline.rows(shown))
    with_facts = plot.picture(data, "svg", "d.jsonl", None)
    without = plot.picture({**data, "timeline": []}, "svg", "d.jsonl", None)
    assert b"facts (filled where the condition holds)" in with_facts and b"Placed" in with_facts
    assert b"facts (filled" not in without


def test_demo_show_titles_a_file_name_with_dollars_as_text():
    from btuf_cli.learning import plot

    shown = demo.parse(demo_text(n=12).encode(), "d.jsonl")
    data = {"demo": ([s.t for s in shown.samples], [list(s.position) for s in shown.samples])}
    data.update(reproduction=data["demo"], generalisation=data["demo"], body="x^{", bodies=(None, None),
                frame="object", name="$\\frac{$", timeline=[])
    png = plot.picture(data, "png", "b$\\frac{$.jsonl", "s$\\frac{$.toml")  # mathtext would raise here
    assert png.startswith(b"\x89PNG")


@pytest.mark.slow
def test_demo_facts_shows_the_output_name_escaped(tmp_path):
    good = tmp_path / "good.jsonl"
    good.write_text(demo_text(conditions=None))
    out = tmp_path / "out\x1b]0;owned\x07.jsonl"
    code, _, err = run_btuf("demo", "facts", good, "-o", out)
    assert code == 0, err
    assert "\x1b" not in err and "\x07" not in err and "out\\x1b]0;owned\\x07.jsonl" in err
    assert demo.read(out).conditions  # the timeline was written


@pytest.mark.slow
def test_demo_facts_over_a_link_writes_the_demonstration_it_points_at(tmp_path):
    good = tmp_path / "good.jsonl"
    good.write_text(demo_text(conditions=None))
    (tmp_path / "link.jsonl").symlink_to("good.jsonl")
    code, _, err = run_btuf("demo", "facts", tmp_path / "link.jsonl")
    assert code == 0, err
    assert (tmp_path / "link.jsonl").is_symlink() and demo.read(good).conditions
