"""The thesis's phase-2 and phase-3 trees, built with btuf's edit commands as
trees/Makefile builds them, for the sweep tests."""

from __future__ import annotations

from pathlib import Path

from btuf_testing import PICK_INSPECT_PLACE, run_btuf


def build_trees(folder: Path) -> tuple[Path, Path]:
    """(phase 2: the plain pick-inspect-place sequence, phase 3: its copy with the chained
    ObstacleRemoved? ← RemoveObstacleWithGripper branch)."""
    plain, chained = folder / "pick_inspect_place.toml", folder / "pick_inspect_place_obstacle.toml"
    steps = [("new", plain, "--name", "pick-inspect-place"), ("add-condition", plain, "ObjectPlacedOnTable")]
    steps += [("add-action", plain, skill) for skill in PICK_INSPECT_PLACE]
    steps += [("new", chained, "--from", plain, "--name", "pick-inspect-place-obstacle"),
              ("chain", chained, "--at", "1", "--condition", "ObstacleRemoved", "--action", "RemoveObstacleWithGripper")]
    for step in steps:
        code, _, err = run_btuf(*step)
        assert code == 0, (step, err)
    return plain, chained
