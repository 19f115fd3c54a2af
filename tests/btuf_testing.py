"""Helpers shared by btuf's tests (a module of its own: conftest names clash across folders)."""

from __future__ import annotations

import shutil
import sys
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


def btuf_executable() -> str:
    """The installed console script beside this interpreter."""
    candidate = Path(sys.executable).with_name("btuf")
    return str(candidate) if candidate.exists() else shutil.which("btuf")
