"""Test support for the pybullet plugin: scene paths, and trees built and run the way
btuf compiles and ticks the thesis's guided structure:

root = Selector(memory=True)[
    Sequence("behaviour", memory=True)[
        Selector("goal", memory=False)[goal conditions..., Sequence("actions", memory=True)[...]],
        Idler],
    SuccessIsFailure(Idler "reset")]
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PLUGIN = os.path.join(ROOT, "plugins", "btuf-pybullet")
TESTS = os.path.join(ROOT, "tests")
for _path in (ROOT, PLUGIN, TESTS):  # run from a source checkout without installing anything
    if _path not in sys.path:
        sys.path.insert(0, _path)

SCENES = os.path.join(ROOT, "scenes")
PICK_PLACE = os.path.join(SCENES, "pick_place.toml")
OBSTACLE = os.path.join(SCENES, "pick_place_obstacle.toml")

import py_trees  # noqa: E402
from py_trees.common import Status  # noqa: E402

from btuf_pybullet import conditions, skills  # noqa: E402

from btuf_testing import PICK_INSPECT_PLACE  # noqa: E402,F401  (re-exported for the tests here)
CHAIN_OBSTACLE = ("chain", "ObstacleRemoved", ["RemoveObstacleWithGripper"])


def node(world, name):
    factory = getattr(skills, name, None) or getattr(conditions, name)
    return factory(world)


def chained(world, condition, actions):
    return py_trees.composites.Selector(
        f"chain {condition}", memory=False,
        children=[node(world, condition),
                  py_trees.composites.Sequence(f"achieve {condition}", memory=True,
                                               children=[node(world, a) for a in actions])],
    )


def guided(world, actions, goals=("ObjectPlacedOnTable",)):
    """The guided base structure with the given action list (names or chain tuples)."""
    items = []
    for a in actions:
        items.append(chained(world, a[1], a[2]) if isinstance(a, tuple) else node(world, a))
    acts = py_trees.composites.Sequence("actions", memory=True, children=items)
    goal = py_trees.composites.Selector("goal", memory=False, children=[node(world, g) for g in goals] + [acts])
    behaviour = py_trees.composites.Sequence("behaviour", memory=True, children=[goal, skills.Idler(world)])
    reset = py_trees.decorators.SuccessIsFailure("reset", child=skills.Idler(world, name="Idler reset"))
    root = py_trees.composites.Selector("root", memory=True, children=[behaviour, reset])
    return root, behaviour


@dataclass
class Result:
    ok: bool          # the behaviour sequence succeeded
    ticks: int
    status: Status    # the root's status (FAILURE when the reset Idler ran)
    failure: str      # the first skill failure under the behaviour, with its reason
    log: list         # (tick, leaf, status, message) whenever a leaf finished


def run(world, root, behaviour, max_ticks=3000, on_step=None):
    """Tick until the root finishes (the btuf engine's loop); judge by the behaviour sequence.

    ``on_step(world)`` runs after every world step (for safety measurements)."""
    log, failure, ticks = [], "", 0
    leaves = [n for n in root.iterate() if not n.children]
    for ticks in range(1, max_ticks + 1):
        before = {id(n): n.status for n in leaves}
        root.tick_once()
        for n in leaves:
            finished = n.status in (Status.SUCCESS, Status.FAILURE) and before[id(n)] != n.status
            if finished or n.status == Status.INVALID and before[id(n)] == Status.RUNNING:
                log.append((ticks, n.name, n.status.value, n.feedback_message))
            if finished and n.status == Status.FAILURE and isinstance(n, skills.MotionSkill) and not failure:
                failure = f"{n.name}: {n.feedback_message}"
        if root.status != Status.RUNNING:
            break
        world.step()
        if on_step is not None:
            on_step(world)
    return Result(behaviour.status == Status.SUCCESS, ticks, root.status, failure, log)


def tick_until_done(world, behaviour, max_ticks=1000):
    """Tick one behaviour like the engine would; return (status, ticks)."""
    for ticks in range(1, max_ticks + 1):
        behaviour.tick_once()
        if behaviour.status != Status.RUNNING:
            return behaviour.status, ticks
        world.step()
    return behaviour.status, max_ticks
