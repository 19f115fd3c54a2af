"""btuf repair in real headless PyBullet: the thesis's subtasks 1-3 (trees/Makefile's
broken trees) each repaired in one kept edit, the repaired trees measured on fresh
episodes, a few mutants of the fault set, and Ray keeping the edits --jobs 1 keeps."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

import mutants
from btuf_cli.document import history
from btuf_testing import btuf_executable

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parent.parent
SCENES = {"subtask1": ["--scene", "pick_place"], "subtask2": ["--scene", "pick_place_obstacle"],
          "subtask3": ["--scene", "pick_place", "--repeat", "2"]}
FIXES = {"subtask1": "GraspObjectWithGripper", "subtask2": "remove", "subtask3": "add-condition"}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The three broken subtask trees, as `make` builds them."""
    folder = tmp_path_factory.mktemp("subtasks")
    shutil.copy(ROOT / "trees" / "Makefile", folder / "Makefile")
    proc = subprocess.run(["make", "-s", f"BTUF={btuf_executable()}", "subtask1.toml", "subtask2.toml",
                           "subtask3.toml"], cwd=folder, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return folder


def repair(folder: Path, tree: str, *options) -> dict:
    proc = subprocess.run([btuf_executable(), "repair", tree, *map(str, options), "--json"], cwd=folder,
                          capture_output=True, text=True)
    assert proc.returncode in (0, 1), proc.stderr
    report = json.loads(proc.stdout)
    assert proc.returncode == (0 if report["reached"] else 1)
    return report


def copy(built: Path, name: str, folder: Path) -> str:
    for path in (f"{name}.toml", f".{name}.toml.history"):
        shutil.copy(built / path, folder / path)
    return f"{name}.toml"


def test_subtask1_is_repaired_in_one_kept_edit(built, tmp_path):
    tree = copy(built, "subtask1", tmp_path)
    report = repair(tmp_path, tree, *SCENES["subtask1"], "--episodes", "2")
    assert report["reached"] and report["kept"] == 1, report
    assert "GraspObjectWithGripper" in report["steps"][0]["command"]
    assert report["before"]["successes"] == 0 and report["after"]["successes"] == 2
    last = history.entries(tmp_path / tree)[-1]
    assert last["by"] == "repair" and "GraspObjectWithGripper" in last["command"]


@pytest.mark.acceptance
@pytest.mark.parametrize("name", list(SCENES))
def test_each_subtask_is_repaired_in_one_edit_that_holds_on_20_fresh_episodes(built, tmp_path, name):
    tree = copy(built, name, tmp_path)
    report = repair(tmp_path, tree, *SCENES[name], "--episodes", "10", "--jobs", "2")
    assert report["reached"] and report["kept"] == 1, report
    assert FIXES[name] in report["steps"][0]["command"]
    fresh = repair(tmp_path, tree, *SCENES[name], "--episodes", "20", "--seed", "1000", "--dry-run", "--jobs", "2")
    assert fresh["kept"] == 0 and fresh["before"]["goal_rate"] >= 0.95, fresh["before"]


@pytest.mark.parametrize("name", ["phase3-swapped-a3", "phase3-branch-removed-bc1", "phase3-wrong-parameter-a4"])
def test_mutants_of_the_phase3_tree_are_repaired_without_lowering_the_rate_on_fresh_seeds(tmp_path, name):
    bases = mutants.build_bases(tmp_path)
    mutant = next(m for m in mutants.mutants(bases) if m.name == name)
    tree = mutant.build(tmp_path, bases)
    report = repair(tmp_path, tree.name, *mutants.SCENE, "--episodes", "4", "--jobs", "2")
    assert report["before"]["goal_rate"] < 0.95 and report["reached"] and report["kept"] == 1, report
    step = report["steps"][0]
    assert step["fresh_after"]["successes"] > step["fresh_before"]["successes"]


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="Ray is not installed")
def test_ray_keeps_the_same_edits_as_jobs_1(built, tmp_path):
    def kept(report):
        return [(s["command"], s["before"], s["after"], s["fresh_before"], s["fresh_after"],
                 [c["command"] for c in s["candidates"]]) for s in report["steps"]]

    one, ray = tmp_path / "one", tmp_path / "ray"
    one.mkdir(), ray.mkdir()
    alone = repair(one, copy(built, "subtask1", one), *SCENES["subtask1"], "--episodes", "3", "--jobs", "1")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    proc = subprocess.run([btuf_executable(), "repair", copy(built, "subtask1", ray), *SCENES["subtask1"],
                           "--episodes", "3", "--executor", "ray", "--jobs", "2", "--json"], cwd=ray,
                          capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert kept(json.loads(proc.stdout)) == kept(alone) and alone["kept"] == 1
    assert (one / "subtask1.toml").read_bytes() == (ray / "subtask1.toml").read_bytes()
