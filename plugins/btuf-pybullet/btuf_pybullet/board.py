"""The plugin's blackboard variables (thesis 3.3.13: skills publish and depend on them).

Every key lives under ``/btuf_pybullet/``: a skill's outcome under its own name
("SUCCESS"/"FAILURE"), plus safety and history variables that conditions read.
Only these keys are cleared on reset, so other users of the blackboard keep theirs.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

from py_trees.blackboard import Blackboard

NAMESPACE = "/btuf_pybullet/"

# Keys with a meaning beyond one skill's outcome.
ARM_FREE = "arm_free"                # bool: the arm is out from under the table
OBJECT_GRASPED = "object_grasped"    # bool: the last grasp held the object
PICK_POSITION = "pick_position"      # [x, y, z] where the object was grasped
# The world's handling history (handling.py) sets these three: what the camera saw since
# the last grasp, and whether the cube was let go on the table since.
INSPECTED_FACES = "inspected_faces"  # sorted list of cube faces turned to the camera while held lifted
OBJECT_INSPECTED = "object_inspected"  # bool: ObjectInspectedWhileLiftedFromTable holds
OBJECT_PLACED = "object_placed"      # bool: the cube was let go on the table since the last grasp
PLACE_TARGET = "place_target"        # [x, y] where the last place aimed
OBSTACLE_REMOVED = "obstacle_removed"  # bool: RemoveObstacleWithGripper succeeded


def key(name: str) -> str:
    """The blackboard key of ``name``."""
    return NAMESPACE + name


def publish(name: str, value) -> None:
    """Set ``/btuf_pybullet/<name>`` on the py_trees blackboard (cleared by every reset)."""
    Blackboard.set(key(name), value)


def read(name: str, default=None):
    """The value of ``/btuf_pybullet/<name>``, or ``default`` when it is not set."""
    try:
        return Blackboard.get(key(name))
    except KeyError:
        return default


def clear() -> None:
    """Remove this plugin's keys (and only those)."""
    for name in [k for k in Blackboard.storage if k.startswith(NAMESPACE)]:
        Blackboard.unset(name)
