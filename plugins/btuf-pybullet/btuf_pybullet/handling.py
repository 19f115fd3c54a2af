"""What the object went through, measured from physics: the history that two facts need.

ObjectPlacedOnTable and ObjectInspectedWhileLiftedFromTable are not states of one
instant: the cube at rest on the table is placed only if a hand put it there, and an
inspection is something the cube went through while held. The world keeps that history
itself, from contacts and poses after every tick (``World.step``), so a person's
demonstration makes these facts true exactly as a skill does; it mirrors it on the
blackboard's history keys (board.py) for trees and world files that read them. Its cost per tick is two or
three contact queries and, while the cube is held lifted, one pose and six dot products.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

from . import board, geom, state

VIEW_RADIUS = 0.08    # m: the cube is in the inspection camera's view within this of scene.inspection.position
INSPECT_FACES = 3     # faces turned to the camera while held lifted in its view ...
INSPECT_TIME = 1.5    # ... during at least this many seconds (the Inspect skill holds it there about 9 s)


class Handling:
    """The cube's handling since the world was built: held or let go, where it was let go,
    and what the inspection camera saw of it since the last grasp."""

    def __init__(self):
        self.held = False               # grasped now (ObjectGraspedWithGripper at the last tick)
        self.released_on_table = False  # the grasp last ended with it touching the table (put down, not dropped)
        self.faces: set[str] = set()    # faces turned to the camera while held lifted in view, since the grasp
        self.in_view = 0.0              # seconds held lifted in the camera's view, since the grasp

    def update(self, world) -> None:
        """After a tick: a new grasp starts a new history; letting go notes where."""
        if world.object is None:
            return
        grasped = state.object_grasped(world) is None
        if grasped and not self.held:
            self.held, self.released_on_table = True, False
            self.faces, self.in_view = set(), 0.0
            board.publish(board.OBJECT_PLACED, False)
            board.publish(board.OBJECT_INSPECTED, False)
            board.publish(board.INSPECTED_FACES, [])
        elif self.held and not grasped:  # let go, or lost: where it was then, not where it lands
            self.held = False
            self.released_on_table = world.normal_force(world.object, world.table) > 0.0
            board.publish(board.OBJECT_PLACED, self.released_on_table)
        if grasped and in_view(world) and state.object_bottom(world) - world.table_top >= state.LIFTED:
            seen = len(self.faces)
            self.faces.update(state.faces_towards(world, world.scene.inspection.camera))
            self.in_view += world.tick_period
            if len(self.faces) != seen:
                board.publish(board.INSPECTED_FACES, sorted(self.faces))
            board.publish(board.OBJECT_INSPECTED, object_inspected(world) is None)

    def save(self) -> dict:
        return {"held": self.held, "released_on_table": self.released_on_table, "faces": sorted(self.faces),
                "in_view": self.in_view}

    @classmethod
    def load(cls, data: dict) -> "Handling":
        """From ``save``'s dict; KeyError, TypeError or ValueError when it is damaged."""
        handling = cls()
        handling.held = bool(data["held"])
        handling.released_on_table = bool(data["released_on_table"])
        handling.faces = {str(f) for f in data["faces"]} & set(state.FACES)
        handling.in_view = float(data["in_view"])
        return handling


def in_view(world) -> bool:
    """Whether the cube is where the inspection camera looks."""
    pos, _ = world.object_pose()
    return geom.norm(geom.sub(pos, world.scene.inspection.position)) <= VIEW_RADIUS


def object_inspected(world):
    """None when the cube, since it was last grasped, was held lifted in the camera's view
    long enough and turned so that INSPECT_FACES faces faced the camera."""
    h = world.handling
    if len(h.faces) >= INSPECT_FACES and h.in_view >= INSPECT_TIME - 1e-9:
        return None
    return (f"the object has not been inspected ({len(h.faces)} of {INSPECT_FACES} faces turned to the camera, "
            f"{h.in_view:.1f} of {INSPECT_TIME:g} s held lifted in its view, since the last grasp)")


def object_placed(world):
    """None when the cube was put down on the table and let go, and rests there."""
    h = world.handling
    if h.held:
        return "the object is held"
    if not h.released_on_table:
        return "the object has not been put down on the table and let go"
    reason = state.resting_on_table(world, world.object, world.object_size)
    return None if reason is None else "the object: " + reason
