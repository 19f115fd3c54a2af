"""The thesis's phase-2 and phase-3 trees, built with btuf's edit commands as
trees/Makefile builds them, for the sweep tests."""

from __future__ import annotations

from pathlib import Path

from btuf_testing import build_phase2, run_btuf


def _ok(_folder, *args) -> None:
    """One command line in this process (its paths absolute), which must succeed."""
    code, _, err = run_btuf(*args)
    assert code == 0, (args, err)


def build_trees(folder: Path) -> tuple[Path, Path]:
    """(phase 2: the plain pick-inspect-place sequence, phase 3: its copy with the chained
    ObstacleRemoved? ← RemoveObstacleWithGripper branch)."""
    plain, chained = folder / "pick_inspect_place.toml", folder / "pick_inspect_place_obstacle.toml"
    build_phase2(_ok, folder, plain)
    _ok(folder, "new", chained, "--from", plain, "--name", "pick-inspect-place-obstacle")
    _ok(folder, "chain", chained, "--at", "1", "--condition", "ObstacleRemoved", "--action", "RemoveObstacleWithGripper")
    return plain, chained
