"""Sharing a tree: learned skills found beside the tree, `btuf requires`, bundles
(`pack`/`unpack`, hostile ones refused), and what a run says about a missing need."""

from __future__ import annotations

import json
import os
import subprocess

import pytest

from btuf_testing import btuf_executable
from test_learning import demo_text


def btuf(cwd, *args, env=None):
    return subprocess.run([btuf_executable(), *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          env=dict(os.environ, **(env or {})))


@pytest.fixture(scope="module")
def taught(tmp_path_factory) -> str:
    """The text of a learned-skill file Reach, taught once from a synthetic demonstration,
    for the null simulator (which lists it but cannot execute it: no physics here)."""
    folder = tmp_path_factory.mktemp("teach")
    (folder / "d.jsonl").write_text(demo_text())
    proc = btuf(folder, "teach", "Reach", "d.jsonl", "--achieves", "Reached",
                env={"BTUF_CACHE_DIR": str(folder / "cache")})
    assert proc.returncode == 0, proc.stderr
    return (folder / "skills" / "Reach.toml").read_text().replace('simulator = "pybullet"', 'simulator = "null"')


@pytest.fixture
def project(tmp_path, taught):
    """proj/t.toml with a Reach leaf, proj/skills/Reach.toml beside it; elsewhere/ is empty."""
    proj = tmp_path / "proj"
    (proj / "skills").mkdir(parents=True)
    (proj / "skills" / "Reach.toml").write_text(taught)
    assert btuf(proj, "new", "t.toml").returncode == 0
    assert btuf(proj, "add-action", "t.toml", "Reach").stdout == "a1\n"
    (tmp_path / "elsewhere").mkdir()
    return proj


# --- learned skills beside the tree -------------------------------------------------


def test_skills_beside_the_tree_are_found_from_any_folder(project, taught):
    elsewhere = project.parent / "elsewhere"
    assert btuf(elsewhere, "add-action", "../proj/t.toml", "Reach").stdout == "a2\n"
    listed = btuf(elsewhere, "skills", "--json")  # no tree: only ./skills/ and BTUF_SKILLS_PATH
    assert "Reach" not in [s["name"] for s in json.loads(listed.stdout)["actions"]]
    checked = btuf(elsewhere, "check", "../proj/t.toml", "--simulator", "null")
    assert "unknown-leaf" not in checked.stdout + checked.stderr
    # A run (its worker processes too) builds the leaf from the tree's skills/: the null world
    # has no physics to execute it, which it says, rather than that the skill is unknown.
    for jobs in ("1", "2"):
        run = btuf(elsewhere, "run", "../proj/t.toml", "--simulator", "null", "--episodes", "2", "--jobs", jobs)
        assert "cannot execute learned skills" in run.stderr and "unknown" not in run.stderr, run.stderr


def test_the_skills_beside_the_tree_come_before_the_current_folders(project, taught):
    elsewhere = project.parent / "elsewhere"
    (elsewhere / "skills").mkdir()
    (elsewhere / "skills" / "Reach.toml").write_text(taught.replace("Learned from", "Other, learned from"))
    shown = btuf(elsewhere, "--no-plugins", "skills", "--json")
    assert "Other" in [s for s in json.loads(shown.stdout)["actions"] if s["name"] == "Reach"][0]["description"]
    code = ("import sys; sys.argv = ['btuf', 'check', '../proj/t.toml', '--simulator', 'null']\n"
            "from btuf_cli.cli import run; run()\n"
            "from btuf_cli.learning import skillfile; print(*skillfile.folders(), sep='\\n')")
    proc = subprocess.run([os.sys.executable, "-c", code], cwd=elsewhere, capture_output=True, text=True)
    assert proc.stdout.splitlines()[-2:] == [str(project / "skills"), str(elsewhere / "skills")], proc.stderr
