"""Every write-related system call of every command, failed (EIO, ENOSPC) or killed in
turn: afterwards the tree and its history agree — the change happened and is recorded,
or neither — and a failure is one line, exit 2, with every byte kept."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import faults
from btuf_cli import cli
from btuf_cli.document import history, store, transaction
from btuf_cli.document.cache import fingerprint

COMMANDS = {
    "new --force": ["new", "{t}", "--force", "--name", "again"],
    "new": ["new", "{d}/fresh.toml"],
    "new --from": ["new", "{d}/copy.toml", "--from", "{o}"],
    "add-action": ["add-action", "{t}", "Wait", "--param", "ticks=2"],
    "add-condition": ["add-condition", "{t}", "FactHolds"],
    "add-node": ["add-node", "{t}", "retry", "--count", "2"],
    "chain": ["chain", "{t}", "--condition", "FactHolds", "--action", "SetFact", "--at", "0"],
    "remove": ["remove", "{t}", "a1"],
    "attach": ["attach", "{t}", "{o}"],
    "undo": ["undo", "{t}"],
    "undo --force": ["undo", "{t}", "--force"],
    "move": ["move", "{t}", "a2", "--at", "0"],
    "set": ["set", "{t}", "a1", "ticks=3", "result=FAILURE"],
    "replace": ["replace", "{t}", "a2", "Wait", "--param", "ticks=2"],
    "redo": ["redo", "{r}"],
    "redo --force": ["redo", "{r}", "--force"],
    "run": ["run", "{t}", "--simulator", "null"],
    "run --world": ["run", "{t}", "--world", "{d}/w.json"],
    "run --world (a new world)": ["run", "{t}", "--simulator", "null", "--world", "{d}/fresh.json"],
    "repair": ["repair", "{d}/broken.toml", "--simulator", "null", "--episodes", "1"],
}


def TREES(folder: Path) -> list[Path]:
    return [folder / name for name in ("t.toml", "other.toml", "fresh.toml", "copy.toml", "r.toml", "broken.toml")]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A folder with a tree of a few edits (and its history), a saved tree to attach, a
    tree whose last change is an undo (to redo), and one that `repair` sets right (its
    goal's fact is set false)."""
    import py_trees  # noqa: F401 - imported once here, so forked children do not each pay for it

    folder = tmp_path_factory.mktemp("base") / "work"
    folder.mkdir()
    t, o, r, b = folder / "t.toml", folder / "other.toml", folder / "r.toml", folder / "broken.toml"
    for argv in (["new", t], ["add-action", t, "Wait"], ["add-condition", t, "FactHolds"], ["add-action", t, "SetFact"],
                 ["new", o], ["add-action", o, "SetFact"], ["new", r], ["add-action", r, "Wait"], ["undo", r],
                 ["new", b], ["add-condition", b, "FactHolds"], ["add-action", b, "SetFact", "--param", "value=false"]):
        assert cli.run([str(a) for a in argv]) == 0
    assert cli.run(["run", str(t), "--simulator", "null", "--world", str(folder / "w.json")]) in (0, 1)
    return folder


def _state(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if not p.name.endswith(".lock")}


def _restore(folder: Path, state: dict) -> None:
    shutil.rmtree(folder)
    folder.mkdir()
    for name, data in state.items():
        (folder / name).write_bytes(data)


def _view(folder: Path) -> dict:
    """What a reader sees: every tree's bytes and its history's entries (times aside), every world file."""
    seen = {path.name: path.read_bytes() for path in sorted(folder.glob("*.json"))}
    for path in sorted(folder.glob("*.toml")):
        entries = [{k: v for k, v in e.items() if k not in ("time", "wall_time")} for e in history.entries(path)]
        seen[path.name] = (path.read_bytes(), entries)
    return seen


def _agree(folder: Path, runs: bool = False) -> None:
    """The invariant: each tree's last recorded change left exactly the file there is; after
    ``runs``, each world file counts the runs t.toml's history records with it."""
    for path in folder.glob("*.toml"):
        changes = [e for e in history.entries(path) if e.get("op") in history.CHANGES]
        assert changes, f"{path.name} has no recorded creation"
        assert changes[-1]["after"] == fingerprint(path.read_text()), f"{path.name} and its history disagree"
    if not runs:  # `new --force` starts a fresh history: the world's runs are not in it any more
        return
    recorded = [Path(e["world"]["file"]).name for e in history.entries(folder / "t.toml") if "world" in e]
    for world in folder.glob("*.json"):
        assert json.loads(world.read_text())["runs"] == recorded.count(world.name), f"{world.name} and the history disagree"


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_write_fails_or_dies_cleanly(base, tmp_path, name):
    folder = tmp_path / "work"
    shutil.copytree(base, folder)
    start = _state(folder)
    argv = [a.format(t=folder / "t.toml", o=folder / "other.toml", r=folder / "r.toml", d=folder) for a in COMMANDS[name]]

    clean = faults.run(argv, folder)
    assert clean.code in (0, 1), clean.stderr  # `run` of this tree fails (exit 1): it is the reset's
    after, calls = _view(folder), clean.calls
    assert calls >= 3, f"{name} made only {calls} write calls: is the seam in place?"
    before = None
    for mode in ("eio", "enospc", "kill"):
        for fault in range(1, calls + 1):
            _restore(folder, start)
            before = before or _view(folder)
            outcome = faults.run(argv, folder, fault, mode)
            where = f"{name}: {mode} at write call {fault} of {calls}"
            assert "Traceback" not in outcome.stderr, where + "\n" + outcome.stderr
            if mode == "kill":
                assert outcome.killed, where
            elif outcome.code not in (0, 1):
                assert outcome.code == 2, f"{where}: exit {outcome.code}: {outcome.stderr}"
                assert outcome.stderr.startswith("btuf: error: ") and outcome.stderr.count("\n") == 1, where
                assert _state(folder) == start, f"{where}: a failed command changed a file"
            view = _view(folder)
            assert view in (before, after), where
            _agree(folder, runs=name.startswith("run"))
            for tree in TREES(folder):  # the next writer settles what the dead one left
                transaction.settle(tree)
                log = history.path_for(tree)
                raw = log.read_text().splitlines() if log.exists() else []
                assert len(raw) == len(history.entries(tree)), f"{where}: a dropped entry is still in the file"
            for world in ("w.json", "fresh.json"):  # the next run of a world removes its stale temporary files
                with store.locked(folder / world):
                    pass
            assert _view(folder) == view, where
            assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")], f"{where}: temporary files left"
