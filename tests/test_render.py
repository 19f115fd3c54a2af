"""`btuf render` and the picture after every edit: DOT goldens, formats, trace colours,
the missing-`dot` message, determinism, and tick order in big trees.

Golden DOT files live in tests/golden/. After an intended change of the picture,
regenerate them with ``BTUF_UPDATE_GOLDEN=1 pytest tests/test_render.py`` and review
the diff before committing.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import stat
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from btuf_cli import children
from btuf_cli.document import edits, store
from btuf_cli.pictures import render
from btuf_cli.cli import app

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden"
ROOT = HERE.parent

runner = CliRunner()
needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz's dot is not installed")


def btuf(*args, env=None):
    return runner.invoke(app, [str(a) for a in args], env=env)


def golden(name: str, text: str) -> None:
    path = GOLDEN / f"{name}.dot"
    if os.environ.get("BTUF_UPDATE_GOLDEN"):
        GOLDEN.mkdir(exist_ok=True)
        path.write_text(text, encoding="utf-8")
        return
    assert path.exists(), f"no golden {path.name}; create it with BTUF_UPDATE_GOLDEN=1 pytest {__file__}"
    assert text == path.read_text(encoding="utf-8"), (
        f"{path.name} differs from the rendering; if the change is intended, regenerate with "
        "BTUF_UPDATE_GOLDEN=1 pytest tests/test_render.py and review the diff"
    )


def bench_module():
    spec = importlib.util.spec_from_file_location("bench_render", ROOT / "bench" / "bench_render.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --- trees -------------------------------------------------------------------


def skeleton():
    return edits.new_guided("skeleton")


def chained():
    tree = edits.new_guided("pick")
    tree, _ = edits.add_leaf(tree, "condition", "ObjectPlacedOnTable")
    tree, _ = edits.add_leaf(tree, "action", "ReachObjectWithArm")
    tree, _ = edits.chain(tree, "ObjectGraspedWithGripper", [("GraspObjectWithGripper", {})])
    tree, _ = edits.add_leaf(tree, "action", "PlaceObjectOnTable", {"speed": 0.5})
    # A chain inside the chained branch (the thesis could not do this; btuf can).
    tree, _ = edits.chain(tree, "ObstacleRemoved", [("RemoveObstacleWithGripper", {})], into="bs1", at=0)
    return tree


def attached():
    other = edits.new_guided("obstacle")
    other, _ = edits.add_leaf(other, "condition", "ObstacleRemoved")
    other, _ = edits.add_leaf(other, "action", "RemoveObstacleWithGripper")
    tree = edits.new_guided("pick")
    tree, _ = edits.add_leaf(tree, "condition", "ObjectPlacedOnTable")
    tree, _ = edits.add_leaf(tree, "action", "PlaceObjectOnTable")
    tree, _ = edits.attach(tree, other, "obstacle", "obstacle.toml")
    return tree


def free():
    tree = edits.new_free("free", "sequence")
    tree, _ = edits.add_leaf(tree, "condition", "FactHolds", {"fact": "door & <open>"}, into="R0")
    tree, (par,) = edits.add_node(tree, "parallel", into="R0", policy=2)
    tree, _ = edits.add_leaf(tree, "action", "Wait", {"duration": 1.5}, into=par)
    tree, _ = edits.add_leaf(tree, "action", "null:SetFact", into=par)
    tree, (retry,) = edits.add_node(tree, "retry", into=par, params={"count": 3})
    tree, _ = edits.add_leaf(tree, "action", "Wait", into=retry)
    tree, (fb,) = edits.add_node(tree, "fallback", into="R0", label="recover", memory=True)
    tree, (inv,) = edits.add_node(tree, "inverter", into=fb)
    tree, _ = edits.add_leaf(tree, "condition", "FactHolds", into=inv)
    tree, (seq,) = edits.add_node(tree, "sequence", into=fb, memory=False)
    tree, _ = edits.add_leaf(tree, "action", "Idler", into=seq)
    return tree


TREES = {"skeleton": skeleton, "chained": chained, "attached": attached, "free": free}


def trace_lines(tree_nodes=("c1", "a1", "S1", "F0", "S0", "R0")):
    return [
        {"tick": 1, "time": 0.0, "node": "c1", "old": "INVALID", "new": "FAILURE", "message": "not yet"},
        {"tick": 1, "time": 0.0, "node": "a1", "old": "INVALID", "new": "RUNNING", "message": ""},
        {"tick": 1, "time": 0.0, "node": "S1", "old": "INVALID", "new": "RUNNING", "message": ""},
        {"tick": 1, "time": 0.0, "node": "F0", "old": "INVALID", "new": "RUNNING", "message": ""},
        {"tick": 1, "time": 0.0, "node": "S0", "old": "INVALID", "new": "RUNNING", "message": ""},
        {"tick": 1, "time": 0.0, "node": "R0", "old": "INVALID", "new": "RUNNING", "message": ""},
        {"tick": 3, "time": 0.05, "node": "a1", "old": "RUNNING", "new": "SUCCESS", "message": ""},
        {"tick": 3, "time": 0.05, "node": "S1", "old": "RUNNING", "new": "SUCCESS", "message": ""},
        {"tick": 3, "time": 0.05, "node": "F0", "old": "RUNNING", "new": "SUCCESS", "message": ""},
    ]


def write_trace(path: Path, lines) -> Path:
    path.write_text("".join(json.dumps(line) + "\n" for line in lines), encoding="utf-8")
    return path


def label_text(dot: str, node_id: str) -> str:
    """A node's label as a reader sees it: tags dropped, spaces collapsed."""
    line = node_attrs(dot, node_id)
    label = line[line.index("label=<") + 7 : line.rindex(">")]
    return " ".join(re.sub(r"<[^>]*>", " ", label).split())


def node_attrs(dot: str, node_id: str) -> str:
    for line in dot.splitlines():
        if line.strip().startswith(f'"{node_id}" [label='):
            return line
    raise AssertionError(f"no node {node_id} in the DOT text")


@pytest.fixture
def pick(tmp_path):
    path = tmp_path / "pick.toml"
    store.write_atomic(path, store.dumps(chained()))
    return path


@pytest.fixture
def small(tmp_path):
    """The guided skeleton with c1 and a1 (the ids trace_lines names)."""
    tree = edits.new_guided("small")
    tree, _ = edits.add_leaf(tree, "condition", "FactHolds")
    tree, _ = edits.add_leaf(tree, "action", "Wait")
    path = tmp_path / "small.toml"
    store.write_atomic(path, store.dumps(tree))
    return path


# --- goldens and notation ----------------------------------------------------


@pytest.mark.parametrize("name", sorted(TREES))
def test_golden_dot(name):
    golden(name, render.to_dot(TREES[name]()))


def test_golden_traced():
    tree = edits.new_guided("small")
    tree, _ = edits.add_leaf(tree, "condition", "FactHolds")
    tree, _ = edits.add_leaf(tree, "action", "Wait")
    changes = [render.Change(x["tick"], x["time"], x["node"], x["old"], x["new"], x["message"]) for x in trace_lines()]
    golden("traced", render.to_dot(tree, render.states_at(changes), render.trace_caption(changes, None)))


def test_notation():
    dot = render.to_dot(free())
    assert label_text(dot, "R0") == "→ R0"
    assert label_text(dot, "pl1") == "⇒ ≥2 pl1"
    assert label_text(dot, "d1") == "◇ retry count=3 d1" and "shape=hexagon" in node_attrs(dot, "d1")
    assert label_text(dot, "d2") == "◇ inverter d2"
    assert label_text(dot, "fb1") == "? recover memory fb1"
    assert label_text(dot, "sq1") == "→ reactive sq1"
    assert label_text(dot, "c1") == "FactHolds? fact=door &amp; &lt;open&gt; c1"  # HTML-escaped
    condition = node_attrs(dot, "c1")
    assert "shape=ellipse" in condition and "filled" not in condition
    action = node_attrs(dot, "a1")
    assert "shape=box" in action and f'fillcolor="{render.ACTION_FILL}"' in action
    assert label_text(dot, "a1") == "Wait duration=1.5 a1"
    assert label_text(dot, "a2") == "null:SetFact a2"
    # ids small under the label
    assert '<FONT POINT-SIZE="8" COLOR="#7a7a7a">a1</FONT>' in action


def test_scaffold_is_quieter_and_branches_are_clusters():
    dot = render.to_dot(chained())
    for scaffold in ("R0", "S0", "F0", "S1", "I1", "I0"):
        assert f'fontcolor="{render.QUIET}"' in node_attrs(dot, scaffold)
    for user in ("c1", "a1", "bc1", "a2"):
        assert f'fontcolor="{render.QUIET}"' not in node_attrs(dot, user)
    assert 'subgraph "cluster_bc1"' in dot and 'subgraph "cluster_bc2"' in dot
    # the nested chain sits inside the outer chain's cluster
    assert dot.index('subgraph "cluster_bc1"') < dot.index('subgraph "cluster_bc2"') < dot.index('"a2" [label')
    dot = render.to_dot(attached())
    assert 'subgraph "cluster_p1"' in dot and "attached: obstacle (from obstacle.toml)" in dot


def test_lr_layout_marks_branches_without_clusters():
    dot = render.to_dot(chained(), rankdir="LR")
    assert "rankdir=LR" in dot and "cluster" not in dot
    assert render.CLUSTER["chained"]["color"] in node_attrs(dot, "bc1") and label_text(dot, "bc1") == "chained ? bc1"


def test_auto_rankdir_keeps_small_trees_top_down_and_lays_wide_ones_left_to_right():
    assert render.auto_rankdir(chained()) == "TB"
    assert render.auto_rankdir(bench_module().build_tree(200, seed=0)) == "LR"


def test_dot_is_deterministic():
    first = render.to_dot(attached())
    assert render.to_dot(attached()) == first
    big = bench_module().build_tree(300, seed=4)
    assert render.to_dot(big) == render.to_dot(big)


def test_dot_is_deterministic_through_the_cli(pick):
    one, two = btuf("render", pick, "-o", "-"), btuf("render", pick)
    assert one.exit_code == two.exit_code == 0
    assert one.stdout == two.stdout == render.to_dot(store.load(pick))


def test_deep_chains_do_not_recurse(tmp_path):
    tree = edits.new_guided("deep")
    tree, ids = edits.add_leaf(tree, "action", "Wait")
    for _ in range(1200):  # deeper than Python's recursion limit
        tree, created = edits.chain(tree, "FactHolds", [("Wait", {})], replace_target=ids[0])
        ids = [created[-1]]
    dot = render.to_dot(tree, rankdir="TB")
    assert dot.count("subgraph") >= 1200 and dot.count("{") == dot.count("}")


# --- formats and output ------------------------------------------------------


def test_stdout_and_dot_file(pick, tmp_path):
    result = btuf("render", pick, "-o", "-")
    assert result.exit_code == 0 and result.stdout.startswith('digraph "pick" {')
    out = tmp_path / "pick.dot"
    assert btuf("render", pick, "-o", out).exit_code == 0
    assert out.read_text(encoding="utf-8") == result.stdout


@pytest.mark.parametrize("name", ["pick.jpg", "pick", "pick.toml"])
def test_bad_suffix_is_exit_2(pick, tmp_path, name):
    result = btuf("render", pick, "-o", tmp_path / name)
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and ".png, .svg, .pdf or .dot" in result.stderr
    assert not (tmp_path / name).exists() or name == "pick.toml"


def test_missing_folder_is_exit_2(pick, tmp_path):
    result = btuf("render", pick, "-o", tmp_path / "nope" / "pick.dot")
    assert result.exit_code == 2 and "no such folder" in result.stderr


@needs_dot
def test_png_decodes(pick, tmp_path):
    out = tmp_path / "pick.png"
    result = btuf("render", pick, "-o", out)
    assert result.exit_code == 0, result.stderr
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert 400 <= width <= 2000 and 300 <= height <= 1500, (width, height)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@needs_dot
def test_svg_and_pdf(pick, tmp_path):
    assert btuf("render", pick, "-o", tmp_path / "pick.svg").exit_code == 0
    svg = (tmp_path / "pick.svg").read_text(encoding="utf-8")
    assert "<svg" in svg and "GraspObjectWithGripper" in svg and "ObstacleRemoved?" in svg
    assert btuf("render", pick, "-o", tmp_path / "pick.pdf").exit_code == 0
    assert (tmp_path / "pick.pdf").read_bytes()[:5] == b"%PDF-"


@needs_dot
def test_big_png_gets_a_lower_dpi_not_a_smear(tmp_path):
    dot = shutil.which("dot")
    wide = render._png_dpi(dot, 'digraph { a [shape=box width=200 label="wide"]; }')
    assert wide == int(render.MAX_PNG_SIDE / 200) or wide == int(render.MAX_PNG_SIDE / 200) - 1
    huge = render._png_dpi(dot, 'digraph { a [shape=box width=2000 label="huge"]; }')
    assert huge == render.MIN_PNG_DPI  # and no lower: use .svg for such trees
    assert render._png_dpi(dot, "digraph { a }") == render.PNG_DPI


# --- Graphviz missing or broken ------------------------------------------------


def test_missing_dot_in_process(pick, tmp_path, monkeypatch):
    monkeypatch.setattr(children, "which", lambda name: None)
    result = btuf("render", pick, "-o", tmp_path / "pick.png")
    assert result.exit_code == 2
    line = result.stderr
    assert line.count("\n") == 1 and "apt-get install graphviz" in line and "brew install graphviz" in line
    assert not (tmp_path / "pick.png").exists()
    assert btuf("render", pick, "-o", tmp_path / "pick.dot").exit_code == 0


def test_missing_dot_subprocess(btuf, pick, tmp_path):
    empty = tmp_path / "bin"
    empty.mkdir()
    proc = btuf("render", pick, "-o", "pick.svg", env={"PATH": str(empty)})
    assert proc.returncode == 2, proc.stderr
    assert "apt-get install graphviz" in proc.stderr and "brew install graphviz" in proc.stderr
    assert proc.stderr.count("\n") == 1
    assert btuf("render", pick, "-o", "pick.dot", env={"PATH": str(empty)}).returncode == 0


def _fake_dot(folder: Path, body: str) -> None:
    folder.mkdir(exist_ok=True)
    script = folder / "dot"
    script.write_text(f"#!/bin/sh\n{body}\n")
    script.chmod(script.stat().st_mode | stat.S_IEXEC)


@pytest.mark.parametrize("body", ["echo 'Error: syntax error in line 1' >&2; exit 1", "kill -SEGV $$"])
def test_crashing_dot_is_exit_3(pick, tmp_path, monkeypatch, body):
    _fake_dot(tmp_path / "bin", body)
    monkeypatch.setenv("PATH", str(tmp_path / "bin") + os.pathsep + os.environ.get("PATH", ""))
    result = btuf("render", pick, "-o", tmp_path / "pick.svg")
    assert result.exit_code == 3, result.stderr
    assert "dot failed" in result.stderr and result.stderr.count("\n") == 1
    assert not list(tmp_path.glob("*.svg")) and not list(tmp_path.glob(".*.tmp"))


@needs_dot
def test_a_drawing_left_unused_stops_its_dot_and_leaves_no_files(tmp_path):
    with render.Drawing(tmp_path / "x.svg") as drawing:
        proc = drawing._job.proc  # started at once, waiting for its DOT text
        assert proc.poll() is None
    assert proc.poll() is not None
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".svg", ".dot"])
def test_an_output_that_is_a_folder_is_bad_input(pick, tmp_path, suffix):
    (tmp_path / f"out{suffix}").mkdir()
    result = btuf("render", pick, "-o", tmp_path / f"out{suffix}")
    assert result.exit_code == 2 and "is a folder" in result.stderr and result.stderr.count("\n") == 1
    assert not list(tmp_path.glob(".*.tmp"))


@needs_dot
def test_a_bad_tree_stops_the_started_dot_and_leaves_no_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("format = 1\nnodes = 3\n")
    result = btuf("render", bad, "-o", tmp_path / "bad.svg")
    assert result.exit_code == 2 and "must be a string" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


# --- drawing ahead (btuf render TREE -o FILE starts dot before Typer loads) ---------


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["render", "t.toml", "-o", "t.svg"], ("t.toml", "t.svg")),
        (["render", "--output", "t.png", "t.toml"], ("t.toml", "t.png")),
        (["render", "t.toml"], None),  # DOT on stdout
        (["render", "t.toml", "-o", "-"], None),
        (["render", "t.toml", "-o", "t.svg", "--trace", "r.jsonl"], None),
        (["render", "t.toml", "-o", "t.svg", "-o", "u.svg"], None),
        (["render", "t.toml", "u.toml", "-o", "t.svg"], None),
        (["render", "t.toml", "-o"], None),
        (["--debug", "render", "t.toml", "-o", "t.svg"], None),
        (["show", "t.toml", "-o", "t.svg"], None),
        (["render", "t.toml", "-ot.svg"], None),
    ],
)
def test_only_the_plain_render_line_is_drawn_ahead(argv, expected):
    from btuf_cli.pictures import ahead

    assert ahead.plain_render_line(argv) == expected


@needs_dot
def test_a_picture_drawn_ahead_is_the_same_and_leaves_no_files(btuf, pick, tmp_path):
    btuf("render", pick, "-o", "ahead.svg", check=0)  # the plain line: drawn ahead
    btuf("render", pick, "--rankdir", "auto", "-o", "usual.svg", check=0)  # drawn as usual
    assert (tmp_path / "ahead.svg").read_bytes() == (tmp_path / "usual.svg").read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ahead.svg", "pick.toml", "usual.svg"]


@needs_dot
def test_problems_drawing_ahead_are_reported_by_the_command(btuf, tmp_path):
    (tmp_path / "bad.toml").write_text("format = 1\n")
    proc = btuf("render", "bad.toml", "-o", "bad.svg", check=2)
    assert proc.stderr.count("\n") == 1 and "not a btuf tree" in proc.stderr
    proc = btuf("render", "missing.toml", "-o", "x.svg", check=2)
    assert proc.stderr.count("\n") == 1 and "no such file" in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


@needs_dot
def test_a_picture_begun_ahead_but_not_taken_is_thrown_away(pick, tmp_path, monkeypatch):
    from btuf_cli.pictures import ahead

    monkeypatch.chdir(tmp_path)
    ahead.begin(["render", "pick.toml", "-o", "x.svg"])
    proc = ahead._begun[2]._job.proc
    assert ahead.take(Path("other.toml"), "x.svg") is None  # another command line: thrown away
    assert proc.poll() is not None and ahead._begun is None
    ahead.begin(["render", "pick.toml", "-o", "x.svg"])
    proc = ahead._begun[2]._job.proc
    ahead.cancel()  # what __main__ does when no command took it
    assert proc.poll() is not None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pick.toml"]


# --- run status from a trace ---------------------------------------------------


def test_trace_colours(small, tmp_path):
    trace = write_trace(tmp_path / "run.jsonl", trace_lines())
    result = btuf("render", small, "--trace", trace, "-o", "-")
    assert result.exit_code == 0, result.stderr
    dot = result.stdout
    fill = {status: f'fillcolor="{colour[0]}"' for status, colour in render.STATUS_COLOUR.items()}
    assert fill["SUCCESS"] in node_attrs(dot, "a1") and fill["SUCCESS"] in node_attrs(dot, "F0")
    assert fill["FAILURE"] in node_attrs(dot, "c1")
    assert fill["RUNNING"] in node_attrs(dot, "S0") and fill["RUNNING"] in node_attrs(dot, "R0")
    assert fill[None] in node_attrs(dot, "I0") and "never ticked" in node_attrs(dot, "I0")
    assert "after tick 3" in dot
    assert f'"F0" -> "c1" [color="{render.STATUS_COLOUR["FAILURE"][1]}"' in dot


def test_tick_shows_the_state_then(small, tmp_path):
    trace = write_trace(tmp_path / "run.jsonl", trace_lines())
    running = f'fillcolor="{render.STATUS_COLOUR["RUNNING"][0]}"'
    for tick in (1, 2):
        dot = btuf("render", small, "--trace", trace, "--tick", tick).stdout
        assert running in node_attrs(dot, "a1") and f"tick {tick} of 3" in dot
    dot = btuf("render", small, "--trace", trace, "--tick", 0).stdout
    assert "never ticked" in node_attrs(dot, "a1")
    dot = btuf("render", small, "--trace", trace, "--tick", 3).stdout
    assert f'fillcolor="{render.STATUS_COLOUR["SUCCESS"][0]}"' in node_attrs(dot, "a1")


def test_invalid_status_is_drawn_halted(small, tmp_path):
    lines = trace_lines() + [{"tick": 4, "time": 0.1, "node": "a1", "old": "SUCCESS", "new": "INVALID", "message": ""}]
    dot = btuf("render", small, "--trace", write_trace(tmp_path / "t.jsonl", lines)).stdout
    assert "dashed" in node_attrs(dot, "a1") and "INVALID at tick 4" in node_attrs(dot, "a1")


def test_episodes(small, tmp_path):
    lines = [dict(x, episode=0) for x in trace_lines()] + [dict(trace_lines()[0], episode=1, new="SUCCESS")]
    trace = write_trace(tmp_path / "eps.jsonl", lines)
    last = btuf("render", small, "--trace", trace)
    assert last.exit_code == 0 and "holds 2 episodes" in last.stderr
    assert f'fillcolor="{render.STATUS_COLOUR["SUCCESS"][0]}"' in node_attrs(last.stdout, "c1")
    assert "never ticked" in node_attrs(last.stdout, "a1")
    first = btuf("render", small, "--trace", trace, "--episode", 0)
    assert first.exit_code == 0 and "holds" not in first.stderr
    assert f'fillcolor="{render.STATUS_COLOUR["FAILURE"][0]}"' in node_attrs(first.stdout, "c1")
    missing = btuf("render", small, "--trace", trace, "--episode", 7)
    assert missing.exit_code == 2 and "no episode 7" in missing.stderr


@pytest.mark.parametrize(
    "content, expect",
    [
        ("not json\n", "bad.jsonl:1: not JSON (Expecting value)"),
        ("[1, 2]\n", "expected a JSON object"),
        ('{"tick": 1, "node": "a1", "new": "DONE"}\n', "'new' must be one of"),
        ('{"tick": "x", "node": "a1", "new": "SUCCESS"}\n', "'tick' must be"),
        ('{"tick": 1, "node": 3, "new": "SUCCESS"}\n', "'node' must be"),
        ("", "no status changes"),
        ('{"tick": 1, "node": "zz9", "new": "SUCCESS"}\n', "none of the trace's node ids (zz9)"),
        ('{"tick": 1, "node": "a1", "new": "SUCCESS", "time": NaN}\n', "bad.jsonl:1: 'time' must be a finite number"),
        ('{"tick": 1, "node": "a1", "new": "SUCCESS", "time": -Infinity}\n', "'time' must be a finite number"),
        ('{"tick": 1, "node": "a1", "new": "SUCCESS", "time": -1}\n', "'time' must be a finite number of seconds, at least 0"),
        ('{"tick": 1, "node": "a1", "new": "SUCCESS", "time": 1e999}\n', "'time' must be a finite number"),
        ('{"tick": 1' + "0" * 5000 + ', "node": "a1", "new": "SUCCESS"}\n', "'tick' must be a non-negative integer"),
        ('{"tick": 1, "node": "a1", "new": "SUCCESS", "message": ' + "[" * 100000 + "]" * 100000 + "}\n",
         "bad.jsonl:1: nested too deeply"),
        ('{"tick": 1, "node": "a1", "new": "SUCCESS", "message": [1]}\n', "bad.jsonl:1: message: [1] is not a string"),
        ('{"tick": 1, "node": "a1", "new": "SUCCESS", "episode": 1.5}\n', "bad.jsonl:1: episode: 1.5 is not a whole"),
        ('{"tick": 1, "node": "a1", "new": "SUCCESS", "colour": "red"}\n', "bad.jsonl:1: unknown field 'colour'"),
    ],
)
def test_bad_trace_is_one_line_exit_2(small, tmp_path, content, expect):
    trace = tmp_path / "bad.jsonl"
    trace.write_text(content, encoding="utf-8")
    result = btuf("render", small, "--trace", trace, "-o", tmp_path / "x.dot")
    assert result.exit_code == 2
    assert expect in result.stderr and result.stderr.count("\n") == 1, result.stderr
    assert not (tmp_path / "x.dot").exists()


@pytest.mark.parametrize("time, expect", [
    ("NaN", "bad.jsonl:1: 'time' must be a finite number"),
    ("1e12", "the trace spans more than 281474976 s of simulated time, more than a Groot2 log holds"),
])
def test_a_trace_no_groot2_log_can_hold_is_one_line_exit_2(small, tmp_path, time, expect):
    trace = tmp_path / "bad.jsonl"
    trace.write_text('{"tick": 1, "time": %s, "node": "a1", "old": "INVALID", "new": "RUNNING"}\n' % time)
    result = btuf("export", small, "--trace", trace, "-o", tmp_path / "x.btlog")
    assert result.exit_code == 2 and expect in result.stderr and result.stderr.count("\n") == 1, result.stderr
    assert not (tmp_path / "x.btlog").exists()


def test_a_trace_message_may_hold_any_line_separator_but_newline(small, tmp_path):
    """``btuf run --trace`` writes messages unescaped (ensure_ascii=False): U+2028, U+0085 and
    the like are part of the line."""
    trace = tmp_path / "t.jsonl"
    lines = [dict(line, message="one\u2028two\x85three\x1cfour") for line in trace_lines()]
    trace.write_text("".join(json.dumps(line, ensure_ascii=False) + "\n" for line in lines), encoding="utf-8")
    result = btuf("render", small, "--trace", trace)
    assert result.exit_code == 0, result.stderr
    assert [c.message for c in render.read_trace(trace)][:1] == ["one\u2028two\x85three\x1cfour"]


def test_trace_problems_named(small, tmp_path):
    assert "no such trace file" in btuf("render", small, "--trace", tmp_path / "none.jsonl").stderr
    result = btuf("render", small, "--tick", 3)
    assert result.exit_code == 2 and "--tick needs --trace" in result.stderr
    trace = write_trace(tmp_path / "run.jsonl", trace_lines())
    assert btuf("render", small, "--trace", trace, "--tick", -1).exit_code == 2


def test_unknown_nodes_warn(small, tmp_path):
    gone = {"tick": 2, "time": 0.0, "node": "gone7", "old": "INVALID", "new": "FAILURE", "message": ""}
    lines = trace_lines() + [gone]
    result = btuf("render", small, "--trace", write_trace(tmp_path / "t.jsonl", lines))
    assert result.exit_code == 0 and "gone7" in result.stderr and "warning" in result.stderr
    assert "gone7" not in result.stdout


@pytest.mark.skipif(shutil.which("dot") is None, reason="needs dot")
def test_trace_from_a_real_run(tmp_path):
    path = tmp_path / "t.toml"
    for args in (["new", path], ["add-condition", path, "FactHolds"], ["add-action", path, "Wait"]):
        assert btuf(*args).exit_code == 0
    trace = tmp_path / "run.jsonl"
    run = btuf("run", path, "--simulator", "null", "--trace", trace)
    assert run.exit_code == 0 and trace.exists(), f"btuf run --trace wrote no trace: {run.stderr.strip()}"
    result = btuf("render", path, "--trace", trace, "-o", tmp_path / "t.svg")
    assert result.exit_code == 0, result.stderr
    assert render.STATUS_COLOUR["SUCCESS"][0] in (tmp_path / "t.svg").read_text(encoding="utf-8")


# --- a picture after every step ------------------------------------------------


def test_render_option_on_edits_keeps_the_picture_up_to_date(tmp_path):
    path, picture = tmp_path / "t.toml", tmp_path / "t.dot"
    assert btuf("new", path, "--render", picture).exit_code == 0
    assert '"S1"' in picture.read_text(encoding="utf-8")
    result = btuf("add-action", path, "Wait", "--render", picture)
    assert result.exit_code == 0 and result.stdout == "a1\n"  # stdout keeps only the new id
    assert picture.read_text(encoding="utf-8") == btuf("render", path).stdout
    assert btuf("undo", path, "--render", picture).exit_code == 0
    assert '"a1"' not in picture.read_text(encoding="utf-8")


def test_btuf_render_environment(tmp_path):
    path, picture = tmp_path / "t.toml", tmp_path / "t.dot"
    assert btuf("new", path).exit_code == 0
    result = btuf("add-condition", path, "FactHolds", env={"BTUF_RENDER": str(picture)})
    assert result.exit_code == 0
    assert "FactHolds?" in picture.read_text(encoding="utf-8")


@needs_dot
def test_render_option_png(tmp_path):
    path, picture = tmp_path / "t.toml", tmp_path / "t.png"
    assert btuf("new", path, "--render", picture).exit_code == 0
    first = picture.read_bytes()
    assert btuf("chain", path, "--condition", "FactHolds", "--action", "SetFact", "--render", picture).exit_code == 0
    assert picture.read_bytes() != first and picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_edits_do_not_import_render(tmp_path):
    code = f"""
import sys
from typer.testing import CliRunner
from btuf_cli.cli import app
runner = CliRunner()
assert runner.invoke(app, ["new", {str(tmp_path / "t.toml")!r}]).exit_code == 0
assert runner.invoke(app, ["add-action", {str(tmp_path / "t.toml")!r}, "Wait"]).exit_code == 0
assert "btuf_cli.pictures.render" not in sys.modules, "an edit imported the renderer"
"""
    env = {k: v for k, v in os.environ.items() if k != "BTUF_RENDER"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env)


def test_render_imports_nothing_heavy():
    code = (
        "import sys, btuf_cli.pictures.render\n"
        "names = ('graphviz', 'pydot', 'py_trees', 'numpy', 'pybullet', 'rich', 'typer')\n"
        "heavy = [m for m in names if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# --- big trees -------------------------------------------------------------------


def _order_violations(tree, dot_text: str) -> list[str]:
    """Nodes whose children dot did not draw in tick order (left to right, or top down in LR)."""
    plain = subprocess.run(["dot", "-Tplain"], input=dot_text.encode(), capture_output=True, check=True).stdout
    return render.order_violations(tree, plain.decode(), "LR" if "rankdir=LR" in dot_text else "TB")


def _drawn_dot(tree, path: Path, monkeypatch, rankdir="auto") -> list[str]:
    """Render through render_to_file; the DOT texts it handed to dot, in order."""
    texts = []
    original = render._DotJob.feed

    def spy(job, text):
        texts.append("".join(text))
        return original(job, texts[-1:])

    monkeypatch.setattr(render._DotJob, "feed", spy)
    render.render_to_file(tree, path, rankdir=rankdir)
    return texts


@needs_dot
@pytest.mark.parametrize("rankdir", ["TB", "LR"])
@pytest.mark.parametrize("seed", [0, 1])
def test_children_in_tick_order(rankdir, seed, tmp_path, monkeypatch):
    tree = bench_module().build_tree(200, seed=seed)
    texts = _drawn_dot(tree, tmp_path / "big.svg", monkeypatch, rankdir)
    assert _order_violations(tree, texts[-1]) == []


@needs_dot
def test_swapped_siblings_are_drawn_again(tmp_path, monkeypatch):
    # A tree where dot 2.43 swaps a leaf and the chained branch beside it (sq4) with
    # the default invisible clusters; render_to_file notices and draws it again.
    tree = bench_module().build_tree(200, seed=1)
    first = render.to_dot(tree, rankdir="TB")
    texts = _drawn_dot(tree, tmp_path / "big.svg", monkeypatch, "TB")
    if not _order_violations(tree, first):
        pytest.skip("this Graphviz keeps the order of this tree at the first try")
    assert len(texts) == 2 and texts[1] == render.to_dot(tree, rankdir="TB", wrap="ancestors")
    assert _order_violations(tree, texts[1]) == []


@needs_dot
@pytest.mark.parametrize("name", sorted(TREES))
def test_goldens_lay_out_in_tick_order(name):
    tree = TREES[name]()
    assert _order_violations(tree, render.to_dot(tree)) == []


@needs_dot
def test_200_node_png_stays_readable(tmp_path):
    path = tmp_path / "big.toml"
    store.write_atomic(path, store.dumps(bench_module().build_tree(200, seed=0)))
    result = btuf("render", path, "-o", tmp_path / "big.png")
    assert result.exit_code == 0, result.stderr
    width, height = struct.unpack(">II", (tmp_path / "big.png").read_bytes()[16:24])
    # drawn at full resolution (no shrink-to-fit) and not a 15:1 strip
    assert max(width, height) <= render.MAX_PNG_SIDE and max(width, height) / min(width, height) < 5
