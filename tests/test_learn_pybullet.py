"""`btuf learn` from demonstrations recorded in real headless PyBullet from key scripts
(seeded): the learned trees are checked, counted and run. `make test` runs a few seeds;
`make acceptance` the issue's twenty."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from btuf_testing import btuf_executable

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parent.parent
KEYS = REPO / "examples"


def btuf(cwd, *args, check=0):
    proc = subprocess.run([btuf_executable(), *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          env=dict(os.environ))
    if check is not None:
        assert proc.returncode == check, (args, proc.stdout, proc.stderr)
    return proc


def _episodes(cwd, tree, seeds: int, *options) -> dict:
    proc = btuf(cwd, "run", tree, "--seed", "1", "--episodes", str(seeds), "--jobs", "2", "--json", *options,
                check=None)
    assert proc.returncode in (0, 1), proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def shown(tmp_path_factory):
    """pick → inspect → place shown at seed 0 of pick_place, and the tree learned from it."""
    folder = tmp_path_factory.mktemp("learn")
    btuf(folder, "demo", "record", "pip.jsonl", "--scene", "pick_place", "--seed", "0",
         "--keys", KEYS / "pick_inspect_place.keys")
    btuf(folder, "learn", "pip.toml", "pip.jsonl")
    return folder


def test_the_tree_learned_from_one_demonstration_is_checked_and_small(shown):
    proc = btuf(shown, "check", "pip.toml", "--scene", "pick_place", "--json")
    assert json.loads(proc.stdout)["errors"] == 0
    stats = json.loads(btuf(shown, "stats", "pip.toml", "--json").stdout)
    assert stats["tbtn"] <= 13.8 and stats["ac"] == 1  # the thesis's phase-2 trees: 13.8 nodes on average


def test_the_learned_tree_does_the_task_on_other_seeds(shown):
    summary = _episodes(shown, "pip.toml", 3, "--scene", "pick_place")
    assert summary["goals"] == 3, summary


@pytest.mark.acceptance
def test_the_learned_tree_does_the_task_in_95_percent_of_20_seeds(shown):
    summary = _episodes(shown, "pip.toml", 20, "--scene", "pick_place")
    assert summary["goals"] >= 19, summary


def test_learning_again_gives_the_same_bytes(shown):
    btuf(shown, "learn", "again.toml", "pip.jsonl", "--name", "pip")
    assert (shown / "again.toml").read_bytes() == (shown / "pip.toml").read_bytes()
