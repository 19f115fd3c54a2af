"""Teaching a reach by demonstration in real headless PyBullet (slow): record what
ReachObjectWithArm did at seed 0, teach it, put it in place of the hand-written reach."""

from __future__ import annotations

import json

import pytest

from btuf_testing import btuf_subprocess, build_phase2, teach_reaches

pytestmark = pytest.mark.slow



btuf = btuf_subprocess


def test_a_reach_taught_from_one_recorded_demonstration_generalises(tmp_path):
    build_phase2(btuf, tmp_path)
    before = (tmp_path / "p2.toml").read_bytes()
    btuf(tmp_path, "run", "p2.toml", "--seed", "0", "--record-demo", "a2=reach.jsonl")
    assert (tmp_path / "p2.toml").read_bytes() == before
    header = json.loads((tmp_path / "reach.jsonl").read_text().splitlines()[0])
    assert header["format"] == "btuf-demo" and header["seed"] == 0 and "object" in header["bodies"]
    teach_reaches(btuf, tmp_path, "reach.jsonl", {"object": "ReachObject", "world": "ReachWorld"})
    # The seeds the world-frame replay misses most (the cube lies farthest from where it was shown).
    rates = {}
    for frame in ("object", "world"):
        proc = btuf(tmp_path, "run", f"{frame}.toml", "--seed", "1", "--episodes", "6", "--jobs", "2", "--json",
                    check=None)
        rates[frame] = json.loads(proc.stdout)["success_rate"]
    assert rates["object"] == 1.0, rates
    assert rates["world"] <= 0.5, rates
    # A demonstration of an action that never ran is not written.
    proc = btuf(tmp_path, "run", "object.toml", "--seed", "0", "--record-demo", "a2=none.jsonl", check=2)
    assert "no action 'a2'" in proc.stderr and not (tmp_path / "none.jsonl").exists()
