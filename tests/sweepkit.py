"""The thesis's phase-2 and phase-3 trees, built with btuf's edit commands as
trees/Makefile builds them, for the sweep tests."""

from __future__ import annotations

from pathlib import Path

from btuf_testing import btuf_ok, build_phase2


def build_trees(folder: Path) -> tuple[Path, Path]:
    """(phase 2: the plain pick-inspect-place sequence, phase 3: its copy with the chained
    ObstacleRemoved? ← RemoveObstacleWithGripper branch)."""
    plain, chained = folder / "pick_inspect_place.toml", folder / "pick_inspect_place_obstacle.toml"
    build_phase2(btuf_ok, folder, plain)
    btuf_ok(folder, "new", chained, "--from", plain, "--name", "pick-inspect-place-obstacle")
    btuf_ok(folder, "chain", chained, "--at", "1", "--condition", "ObstacleRemoved", "--action", "RemoveObstacleWithGripper")
    return plain, chained
