"""Helpers shared by btuf's tests (a module of its own: conftest names clash across folders)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path


#: The thesis's pick-inspect-place task: its six skills in tick order.
PICK_INSPECT_PLACE = [
    "FreeArmFromUnderneathTable",
    "ReachObjectWithArm",
    "GraspObjectWithGripper",
    "LiftObjectFromTableWithArm",
    "InspectObjectWhileLiftedFromTable",
    "PlaceObjectOnTable",
]


def build_phase2(btuf, folder, tree="p2.toml") -> None:
    """The thesis's phase-2 tree, with trees/Makefile's edits; ``btuf(folder, *args)`` runs
    one command and checks its exit code."""
    btuf(folder, "new", tree, "--name", "pick-inspect-place")
    btuf(folder, "add-condition", tree, "ObjectPlacedOnTable")
    for skill in PICK_INSPECT_PLACE:
        btuf(folder, "add-action", tree, skill)


def btuf_ok(_folder, *args) -> None:
    """One command line in this process (its paths absolute), which must succeed: a
    ``btuf`` for build_phase2 that costs milliseconds, not an interpreter's start."""
    code, _, err = run_btuf(*args)
    assert code == 0, (args, err)


def teach_reaches(btuf, folder, demo: str, names: dict[str, str]) -> None:
    """For each frame of ``names`` (frame -> skill name), teach the reach recorded in ``demo``
    with ReachObjectWithArm's facts and put it in place of p2.toml's reach (a2): FRAME.toml."""
    for frame, name in names.items():
        btuf(folder, "teach", name, demo, "--frame", frame,
             "--requires", "!ArmBlockedByTable", "--achieves", "ObjectReachedWithArm")
        btuf(folder, "new", f"{frame}.toml", "--from", "p2.toml")
        btuf(folder, "remove", f"{frame}.toml", "a2")
        btuf(folder, "add-action", f"{frame}.toml", name, "--at", "1")


def btuf_subprocess(cwd, *args, check=0, env=None):
    """One command line through the installed console script in ``cwd``; its exit code is
    checked unless ``check`` is None."""
    proc = subprocess.run([btuf_executable(), *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          env=env or dict(os.environ))
    if check is not None:
        assert proc.returncode == check, (args, proc.stdout, proc.stderr)
    return proc


def btuf_executable() -> str:
    """The installed console script beside this interpreter."""
    candidate = Path(sys.executable).with_name("btuf")
    return str(candidate) if candidate.exists() else shutil.which("btuf")


def run_btuf(*args) -> tuple[int, str, str]:
    """Run one btuf command line in this process, as the console script does: (exit code,
    stdout, stderr). Faster than a subprocess, with the same exit codes and one-line errors."""
    import contextlib
    import io

    from btuf_cli import cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.run([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def make_dist(site: Path, name: str, module_source: str, ep_name: str | None = None) -> None:
    """A minimal installed distribution in folder ``site`` (put it on PYTHONPATH): a
    module plus a dist-info with an entry point in btuf's group."""
    ep_name = ep_name or name
    (site / f"{name}.py").write_text(textwrap.dedent(module_source))
    info = site / f"{name}-0.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.3\n")
    (info / "entry_points.txt").write_text(f"[btuf]\n{ep_name} = {name}\n")


def replay_log(tree: Path, folder: Path, sources: Path | None = None) -> Path:
    """Rebuild ``tree`` in the empty ``folder`` from its `btuf log` lines alone (runs
    skipped), as a person would paste them into a shell; files the commands read (a
    ``new --from`` or ``attach`` source) are copied from ``sources`` first. The commands
    must name their files relative to the tree's folder. Returns the rebuilt tree."""
    import os
    import shlex

    code, out, err = run_btuf("log", tree)
    assert code == 0, err
    if sources is not None:
        for path in sources.iterdir():
            if path.is_file() and path.name != tree.name and not path.name.startswith("."):
                shutil.copy(path, folder / path.name)
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        for line in out.splitlines():
            number, _time, op, command, *_note = line.split("\t")
            if op == "run":
                continue
            words = shlex.split(command)
            assert words[0] == "btuf", line
            code, _, err = run_btuf(*words[1:])
            allowed = (0, 1) if words[1] == "check" else (0,)  # `check --save` exits 1 on an error it found
            assert code in allowed, f"line {number} `{command}` did not replay: {err}"
    finally:
        os.chdir(cwd)
    return folder / tree.name


def modules_loaded(argv, cwd, modules) -> tuple:
    """Run ``btuf ARGV`` in a fresh interpreter, as the console script runs it; return the
    finished process, which of ``modules`` it imported, and its stderr without that report.
    One place for every test that keeps heavy imports off a command's path."""
    import subprocess

    code = (f"import sys; sys.argv = ['btuf', *{[str(a) for a in argv]!r}]\n"
            "from btuf_cli.cli import run\ncode = run()\n"
            f"print('loaded:', *(m for m in {tuple(modules)!r} if m in sys.modules), file=sys.stderr)\n"
            "sys.exit(code)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True)
    before, _, report = proc.stderr.rstrip("\n").rpartition("\n")
    if not report.startswith("loaded:"):  # the command never got to the report: it crashed
        raise AssertionError(f"btuf {' '.join(map(str, argv))} did not finish: {proc.stderr}")
    return proc, report.split()[1:], before


def episode_counts(full: int = 20, quick: int = 3) -> list:
    """Parameters for a test that measures a rate over randomized episodes: a quick run of
    ``quick`` episodes, which `make test` runs so the code path is always exercised, and the
    full measurement of ``full`` episodes, marked ``acceptance`` (run by `make acceptance`)."""
    import pytest

    return [pytest.param(quick, id=f"{quick}-episodes"),
            pytest.param(full, id=f"{full}-episodes", marks=pytest.mark.acceptance)]
