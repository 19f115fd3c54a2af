"""Outputs never replace inputs: every command that writes a file refuses (exit 2, one
line, before anything is written) an output that is one of its inputs or a file of
btuf's that it does not own, also through a symbolic or a hard link; and the re-writes
that are a command's own (a repeated --trace, the world of `run --world`, the picture
after every edit, `sweep --resume`, re-teaching a skill) still work."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
from pathlib import Path

import pytest

from btuf_cli.document import outputs
from btuf_testing import run_btuf
from test_learning import demo_text

NULL = ("--simulator", "null")
SWEEP = ("sweep", "t.toml", *NULL, "-o", "rep.json", "--episodes")


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    """One folder with a file of every kind btuf writes: two trees with their histories
    and locks, a world file, a trace, a results file, a learned skill, a demonstration,
    a key script, an XML export, and files that are no one's (notes, a picture)."""
    folder = tmp_path_factory.mktemp("template")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("BTUF_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        patch.chdir(folder)
        for argv in (["new", "t.toml"], ["add-action", "t.toml", "Wait"], ["new", "u.toml"],
                     ["run", "t.toml", *NULL, "--world", "w.json"], ["run", "t.toml", *NULL, "--trace", "tr.jsonl"],
                     ["export", "t.toml", "-o", "x.xml"]):
            code, _, err = run_btuf(*argv)
            assert code == 0, (argv, err)
        Path("d.jsonl").write_text(demo_text())
        code, _, err = run_btuf("teach", "Reach", "d.jsonl")
        assert code == 0, err
        Path("r.results.jsonl").write_text('{"btuf_sweep":1,"episodes":1}\n{"tree":0,"cell":0,"episode":0}\n')
        Path("k.keys").write_text("0 space\n1 enter\n")
        Path("notes.txt").write_text("my notes\n")
        Path("pic.png").write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    return folder


@pytest.fixture
def folder(template, tmp_path, monkeypatch):
    """A copy of the template, with links to its files: ``L-NAME`` (symbolic) and
    ``H-NAME`` (hard) for the tree, the world file, the trace and the demonstration,
    under names with the suffix each command asks for."""
    work = tmp_path / "w"
    shutil.copytree(template, work, symlinks=True)
    for name, suffixes in {"t.toml": (".toml", ".dot", ".xml", ".mp4", ".btlog"), "w.json": (".png", ".dot"),
                           "tr.jsonl": (".dot", ".btlog"), "d.jsonl": (".toml", ".png"), "u.toml": (".dot",),
                           "x.xml": (".toml",)}.items():
        for suffix in suffixes:
            stem = name.split(".")[0]
            (work / f"L-{stem}{suffix}").symlink_to(name)
            os.link(work / name, work / f"H-{stem}{suffix}")
    monkeypatch.chdir(work)
    return work


def snapshot(folder: Path) -> dict:
    """Every file and link below ``folder``: its bytes' hash, or where a link points."""
    found = {}
    for path in sorted(folder.rglob("*")):
        key = str(path.relative_to(folder))
        if path.is_symlink():
            found[key] = "-> " + os.readlink(path)
        elif path.is_file():
            found[key] = hashlib.sha256(path.read_bytes()).hexdigest()
        else:
            found[key] = "folder"
    return found


REFUSED = [
    # the results file of a sweep: only a btuf results file may be there
    (SWEEP + ("1", "--results", "notes.txt"), "not a btuf sweep results file"),
    (SWEEP + ("1", "--results", "pic.png"), "not a btuf sweep results file"),
    (SWEEP + ("1", "--results", "skills/Reach.toml"), "is a learned-skill file"),
    (SWEEP + ("1", "--results", "w.json"), "is a btuf world file"),
    (SWEEP + ("1", "--results", "t.toml"), "is the tree"),
    (SWEEP + ("1", "--picture", "w.json"), "is a btuf world file"),
    (("sweep", "t.toml", *NULL, "--episodes", "1", "-o", "L-t.dot"), "is the tree"),
    # run: the world file, the trace, the Groot2 log, the demonstration, the video
    (("run", "t.toml", *NULL, "--world", "w.json", "--trace", "w.json"), "is the world file itself"),
    (("run", "t.toml", *NULL, "--world", "w.json", "--trace", "H-w.dot"), "is the world file w.json itself"),
    (("run", "t.toml", *NULL, "--world", "t.toml"), "is the tree itself"),
    (("run", "t.toml", *NULL, "--world", "u.toml"), "is a btuf tree"),
    (("run", "t.toml", *NULL, "--world", "d.jsonl"), "is a btuf demonstration"),
    (("run", "t.toml", *NULL, "--world", "tr.jsonl"), "is a trace"),
    (("run", "t.toml", *NULL, "--trace", "w.json"), "is a btuf world file"),
    (("run", "t.toml", *NULL, "--trace", "d.jsonl"), "is a btuf demonstration"),
    (("run", "t.toml", *NULL, "--trace", "r.results.jsonl"), "is a btuf sweep results file"),
    (("run", "t.toml", *NULL, "--trace", "skills/Reach.toml"), "is a learned-skill file (of the skill Reach)"),
    (("run", "t.toml", *NULL, "--trace", ".u.toml.history"), "history"),
    (("run", "t.toml", *NULL, "--trace", "H-t.toml"), "is the tree t.toml itself"),
    (("run", "t.toml", *NULL, "--trace", "notes.txt", "--scene", "notes.txt"), "is the scene file itself"),
    (("run", "t.toml", *NULL, "--btlog", "L-t.btlog"), "is the tree t.toml itself"),
    (("run", "t.toml", *NULL, "--btlog", "H-tr.btlog"), "is a trace"),
    (("run", "t.toml", *NULL, "--record-demo", "a1=u.toml"), "is a btuf tree"),
    (("run", "t.toml", *NULL, "--record-demo", "a1=w.json"), "is a btuf world file"),
    (("run", "t.toml", *NULL, "--record-demo", "a1=tr.jsonl", "--trace", "tr.jsonl"), "is the trace itself"),
    (("run", "t.toml", *NULL, "--video", "L-t.mp4"), "is the tree t.toml itself"),
    # teach: the demonstrations it reads, trees, another skill's file
    (("teach", "Other", "d.jsonl", "-o", "t.toml"), "is a btuf tree"),
    (("teach", "Other", "d.jsonl", "-o", "L-t.toml"), "is a btuf tree"),
    (("teach", "Other", "d.jsonl", "-o", "H-t.toml"), "is a btuf tree"),
    (("teach", "Other", "d.jsonl", "-o", "skills/Reach.toml"), "is a learned-skill file (of the skill Reach)"),
    (("teach", "Other", "d.jsonl", "-o", "H-d.toml"), "is the demonstration d.jsonl itself"),
    (("teach", "Other", "d.jsonl", "-o", "L-d.toml"), "is the demonstration d.jsonl itself"),
    # demo record: trees, the key script, other files of btuf's
    (("demo", "record", "t.toml", "--keys", "k.keys", *NULL), "is a btuf tree"),
    (("demo", "record", "L-t.toml", "--keys", "k.keys", *NULL), "is a btuf tree"),
    (("demo", "record", "w.json", "--keys", "k.keys", *NULL), "is a btuf world file"),
    (("demo", "record", "skills/Reach.toml", "--keys", "k.keys", *NULL), "is a learned-skill file"),
    (("demo", "show", "d.jsonl", "-o", "L-d.png"), "is the demonstration shown d.jsonl itself"),
    # demo facts: over DEMO by default, never over a tree, a skill, the world it replays in
    (("demo", "facts", "d.jsonl", "-o", "t.toml"), "is a btuf tree"),
    (("demo", "facts", "d.jsonl", "-o", "L-t.toml"), "is a btuf tree"),
    (("demo", "facts", "d.jsonl", "-o", ".t.toml.history"), "history"),
    (("demo", "facts", "d.jsonl", "-o", "skills/Reach.toml"), "is a learned-skill file"),
    (("demo", "facts", "d.jsonl", "-o", "w.json"), "is a btuf world file"),
    (("demo", "facts", "d.jsonl", "--world", "w.json", "-o", "H-w.png"), "is the world file w.json itself"),
    (("demo", "facts", "d.jsonl", "-o", "notes.txt", "--scene", "notes.txt"), "is the scene file itself"),
    # new and import: another tree's history or lock, the files they read, other kinds
    (("new", ".t.toml.history", "--force"), "history"),
    (("new", ".t.toml.history"), "history"),
    (("new", ".t.toml.lock"), "lock"),
    (("new", ".v.toml.history"), "history"),
    (("new", "w.json", "--force"), "is a btuf world file"),
    (("new", "skills/Reach.toml", "--force"), "is a learned-skill file"),
    (("new", "u.toml", "--force", "--from", "u.toml"), "is the copied tree itself"),
    (("new", "n.toml", "--render", "L-t.dot"), "is a btuf tree"),
    (("import", "x.xml", "--force", "-o", ".t.toml.history"), "history"),
    (("import", "x.xml", "--force", "-o", ".t.toml.lock"), "lock"),
    (("import", "x.xml", "--force", "-o", "x.xml"), "is the imported XML file itself"),
    (("import", "x.xml", "--force", "-o", "H-x.toml"), "is the imported XML file x.xml itself"),
    (("import", "x.xml", "-o", "n.toml", "--render", "x.xml"), "is the imported XML file itself"),
    # the picture after an edit, render, export, world snapshot, world new
    (("add-action", "t.toml", "Wait", "--render", "u.toml"), "is a btuf tree"),
    (("add-action", "t.toml", "Wait", "--render", "H-w.dot"), "is a btuf world file"),
    (("attach", "t.toml", "u.toml", "--render", "L-u.dot"), "is the attached tree u.toml itself"),
    (("render", "t.toml", "--trace", "tr.jsonl", "-o", "L-tr.dot"), "is the trace tr.jsonl itself"),
    (("render", "t.toml", "-o", "H-w.dot"), "is a btuf world file"),
    (("export", "t.toml", "-o", "L-t.xml"), "is the tree t.toml itself"),
    (("export", "t.toml", "--trace", "tr.jsonl", "-o", "H-tr.btlog"), "is the trace tr.jsonl itself"),
    (("world", "snapshot", "w.json", "-o", "H-w.png"), "is the world file w.json itself"),
    (("world", "new", "t.toml", *NULL), "is a btuf tree"),
    (("world", "new", ".u.toml.lock", *NULL), "lock"),
]


@pytest.mark.parametrize("argv, says", REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_an_output_that_would_replace_an_input_or_a_file_of_btufs_is_refused(folder, argv, says):
    before = snapshot(folder)
    code, out, err = run_btuf(*argv)
    assert code == 2, (code, out, err)
    assert err.startswith("btuf: error: ") and err.count("\n") == 1, err
    assert says in err, err
    assert snapshot(folder) == before


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz's dot is not installed")
def test_a_picture_begun_ahead_by_the_console_script_replaces_nothing(folder, btuf):
    before = snapshot(folder)  # `btuf render TREE -o FILE` starts dot before the command runs
    proc = btuf("render", "t.toml", "-o", "H-w.png", cwd=folder)
    assert proc.returncode == 2 and "H-w.png: is a btuf world file" in proc.stderr, proc.stderr
    assert snapshot(folder) == before


def test_btuf_render_refused_before_an_edit(folder, monkeypatch):
    monkeypatch.setenv("BTUF_RENDER", "w.json")
    before = snapshot(folder)
    code, _, err = run_btuf("add-action", "t.toml", "Wait")
    assert code == 2 and "w.json: is a btuf world file" in err
    assert snapshot(folder) == before


@pytest.mark.parametrize("name, kind", [
    ("t.toml", outputs.TREE), (".t.toml.history", outputs.HISTORY), (".t.toml.lock", outputs.LOCK),
    ("w.json", outputs.WORLD), ("r.results.jsonl", outputs.RESULTS), ("skills/Reach.toml", outputs.SKILL),
    ("d.jsonl", outputs.DEMO), ("tr.jsonl", outputs.TRACE), ("notes.txt", None), ("pic.png", None), ("x.xml", None),
    ("skills", None), ("missing", None),
])
def test_each_kind_of_btufs_files_is_told_by_its_content_or_name(folder, name, kind):
    assert outputs.kind_of(folder / name) == kind


def test_a_history_is_told_by_its_content_under_any_name(folder):
    shutil.copy(folder / ".t.toml.history", folder / "copy.jsonl")
    assert outputs.kind_of(folder / "copy.jsonl") == outputs.HISTORY


def test_a_fifo_is_never_opened(folder):
    os.mkfifo(folder / "pipe")
    assert outputs.kind_of(folder / "pipe") is None  # would block forever if it were opened
    before = snapshot(folder)
    code, _, err = run_btuf(*SWEEP, "1", "--results", "pipe")
    assert code == 2 and "pipe: is not a plain file" in err
    assert snapshot(folder) == before


PIPES = ("pipe", "pipe.png", "pipe.toml", "pipe.xml", "pipe.json")


@pytest.mark.parametrize("argv", [
    ("demo", "facts", "d.jsonl", "-o", "pipe"), ("demo", "show", "d.jsonl", "-o", "pipe.png"),
    ("teach", "Other", "d.jsonl", "-o", "pipe.toml"), ("run", "t.toml", *NULL, "--trace", "pipe"),
    ("run", "t.toml", *NULL, "--world", "pipe"), ("render", "t.toml", "-o", "pipe.png"),
    ("export", "t.toml", "-o", "pipe.xml"), ("new", "pipe.toml", "--force"),
    ("sweep", "t.toml", *NULL, "--episodes", "1", "-o", "pipe.json"),
], ids=" ".join)
def test_an_output_that_is_no_plain_file_is_refused_not_renamed_over(folder, argv):
    """Renaming over ``/dev/null`` as root would replace the device: a FIFO stands for it."""
    for name in PIPES:
        os.mkfifo(folder / name)
    before = snapshot(folder)
    code, _, err = run_btuf(*argv)
    assert code == 2, err
    assert err.startswith("btuf: error: ") and "is not a plain file" in err and err.count("\n") == 1, err
    assert snapshot(folder) == before
    assert all(stat.S_ISFIFO(os.stat(folder / name).st_mode) for name in PIPES)


# --- what a command owns, it may write again -------------------------------------------


def test_a_repeated_trace_and_world_are_written_again(folder):
    for _ in range(2):
        code, _, err = run_btuf("run", "t.toml", *NULL, "--world", "w.json", "--trace", "tr.jsonl")
        assert code == 0, err
    assert json.loads((folder / "w.json").read_text())["runs"] == 3
    assert outputs.kind_of(folder / "tr.jsonl") == outputs.TRACE


def test_the_picture_after_every_edit_is_drawn_again(folder, monkeypatch):
    for argv in (["add-action", "t.toml", "Wait", "--render", "pic.dot"], ["undo", "t.toml", "--render", "pic.dot"]):
        code, _, err = run_btuf(*argv)
        assert code == 0, err
    first = (folder / "pic.dot").read_text()
    monkeypatch.setenv("BTUF_RENDER", "pic.dot")
    code, _, err = run_btuf("add-action", "t.toml", "Wait")
    assert code == 0, err
    assert (folder / "pic.dot").read_text() != first


def test_a_tree_replaces_a_tree_with_force(folder):
    code, _, err = run_btuf("new", "u.toml", "--force", "--from", "t.toml")
    assert code == 0, err
    code, _, err = run_btuf("import", "x.xml", "-o", "u.toml", "--force")
    assert code == 0, err


def test_sweep_resumes_its_own_results_file(folder):
    code, _, err = run_btuf(*SWEEP, "2")
    assert code == 0, err
    results = folder / "rep.results.jsonl"
    lines = results.read_text().splitlines()
    results.write_text("\n".join(lines[:2]) + "\n")  # as if it was stopped after one episode
    code, _, err = run_btuf(*SWEEP, "2", "--resume")
    assert code == 0 and "1 of 2 episodes done" in err, err
    assert results.read_text().splitlines() == lines


def test_teach_writes_its_own_skill_again(folder):
    skill = folder / "skills" / "Reach.toml"
    before = skill.read_bytes()
    code, out, err = run_btuf("teach", "Reach", "d.jsonl", "-o", skill)
    assert code == 0 and out == f"{skill}\n", err
    assert skill.read_bytes() == before
