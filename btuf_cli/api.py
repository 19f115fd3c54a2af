"""What a plugin author needs: the hook marker and the records a plugin registers.

A btuf plugin is a Python distribution with an entry point in the group ``btuf``
pointing at a module (or object) with hook implementations::

    # pyproject.toml
    [project.entry-points.btuf]
    my_skills = "my_skills"

    # my_skills.py
    from btuf_cli.api import Param, Skill, hookimpl

    @hookimpl
    def btuf_register_skills(register):
        register(Skill(
            name="WaveHand",
            description="Wave the hand twice.",
            factory="my_skills.behaviours:WaveHand",   # imported only when a run starts
            params=(Param("times", int, 2, "how often to wave"),),
            simulators=("pybullet",),
            achieves=("HandWaved",),
        ))

Registering must stay cheap: name behaviours by a ``"module:attribute"`` string
(or pass a callable defined in a light module) so that listing skills or
editing a tree never imports py_trees, numpy or a simulator.

A factory is called as ``factory(sim, **params)`` when a run starts, with the
simulator instance and the node's parameters (typed, defaults filled in), and
returns a ``py_trees.behaviour.Behaviour``. Actions return RUNNING while they
work; conditions return SUCCESS or FAILURE, never RUNNING (a condition's RUNNING, like
an exception or a return value that is no status, fails the leaf and is listed in the
run's ``errors``).

Each leaf an edit adds records the plugin that registered it (the entry point's name),
so a plugin installed later with the same name changes nothing for existing trees.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Union

import pluggy

from btuf_cli.errors import BtufError, SimulatorError  # re-exported for plugins

hookimpl = pluggy.HookimplMarker("btuf")

#: The version of this plugin interface: a minor version adds optional fields (with
#: defaults that keep what existing plugins meant), a major one changes what they mean.
#: 1.1: ``Skill.skips_when_achieved``; ``Param.shown``.
API_VERSION = "1.1"

#: A factory: a callable, or a lazy ``"package.module:attribute"`` reference.
Factory = Union[str, Callable[..., Any]]

#: Parameter types a tree file can store.
PARAM_TYPES = {int: "int", float: "float", bool: "bool", str: "str"}


def _of_type(value, kind: type) -> bool:
    """Whether ``value`` fits a parameter type (an int is a fine float, a bool is no number)."""
    if kind is bool or isinstance(value, bool):
        return kind is bool and isinstance(value, bool)
    return isinstance(value, (int, float) if kind is float else kind)


@dataclass(frozen=True)
class Param:
    """One declared parameter of a skill or condition.

    ``choices`` (the only values allowed) and ``min``/``max`` (inclusive bounds, for
    numbers) are optional; btuf refuses other values when a tree is edited or run, and
    ``btuf skills`` shows them.

    ``shown`` (API 1.1, optional): how the parameter shows in a demonstration, for ``btuf
    learn``: a ``"module:function"`` reference (imported only while learning) or a callable,
    called as ``shown(segment)`` with a :class:`Shown` and returning the value the person
    demonstrated, or None where the demonstration does not show it (the default stays).
    Round the value to the precision that matters: a value equal to the default is left out.
    """

    name: str
    type: type = str
    default: Any = None
    help: str = ""
    choices: tuple = ()
    min: int | float | None = None
    max: int | float | None = None
    shown: Factory | None = None

    def __post_init__(self):
        if self.type not in PARAM_TYPES:
            raise TypeError(f"parameter {self.name!r}: type must be one of int, float, bool, str")
        numeric = self.type in (int, float)
        for value in self.choices:
            if not _of_type(value, self.type):
                raise TypeError(f"parameter {self.name!r}: choice {value!r} is not a {self.type_name}")
        for bound in ("min", "max"):
            value = getattr(self, bound)
            if value is None:
                continue
            if not numeric or isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"parameter {self.name!r}: {bound} is for int and float parameters, as a number")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise TypeError(f"parameter {self.name!r}: min {self.min} is above max {self.max}")
        if self.shown is not None and not (callable(self.shown) or (isinstance(self.shown, str) and ":" in self.shown)):
            raise TypeError(f"parameter {self.name!r}: shown must be a callable or a \"module:function\" reference")

    @property
    def type_name(self) -> str:
        return PARAM_TYPES[self.type]


@dataclass(frozen=True)
class Shown:
    """One segment of a demonstration, as ``Param.shown`` sees it (API 1.1).

    ``samples``: the whole demonstration's samples, in order, each with ``t`` (s),
    ``position`` (m, world), ``orientation`` (x, y, z, w), ``gripper`` (m), ``joints`` (rad)
    and ``facts`` (the frozenset of conditions that held, smoothed as the segmentation saw
    them); ``start`` and ``end``: the indices of the segment's first and last sample (at
    ``end`` the facts it achieved first hold); ``bodies``: the free bodies' poses at the start
    (name → {"position", "orientation"}); ``skill``: the skill that explains the segment.
    """

    samples: tuple
    start: int
    end: int
    bodies: dict
    skill: str


@dataclass(frozen=True)
class Skill:
    """An action (a robot skill): a leaf that returns RUNNING while it works.

    ``requires``, ``achieves`` and ``violates`` name facts (condition names without
    the ``?``, or ``Name(key=value, …)`` for a condition with parameters) for run
    suggestions and static checks (Ögren's design criteria).

    ``skips_when_achieved`` (API 1.1): True when the skill, its requirements met, succeeds
    at once and changes nothing if every fact it ``achieves`` holds already; its
    ``violates`` then happen only when it acts. False (the default) means they may happen
    whenever it succeeds.
    """

    name: str
    description: str
    factory: Factory
    params: tuple[Param, ...] = ()
    simulators: tuple[str, ...] = ()
    requires: tuple[str, ...] = ()
    achieves: tuple[str, ...] = ()
    violates: tuple[str, ...] = ()
    skips_when_achieved: bool = False

    kind = "action"


@dataclass(frozen=True)
class Condition:
    """A condition: a check of world state that returns SUCCESS or FAILURE in one tick."""

    name: str
    description: str
    factory: Factory
    params: tuple[Param, ...] = ()
    simulators: tuple[str, ...] = ()
    requires: tuple[str, ...] = ()
    achieves: tuple[str, ...] = ()
    violates: tuple[str, ...] = ()

    kind = "condition"


@dataclass(frozen=True)
class Simulator:
    """A simulator: ``factory(gui=False, **options)`` returns an object with the
    simulator interface (see :class:`SimulatorInterface`); the options come from
    ``btuf run --sim-option key=value`` (raise BtufError for one it does not take).

    ``facts`` are what holds (``"X"``) or does not hold (``"!X"``) whenever a run starts
    in this world, whatever the scene; with ``closed_world`` every other fact that skills
    declare does not hold at the start (the ``null`` world starts empty). ``btuf check``
    reasons from them; facts it is not told about are left to the world.
    """

    name: str
    description: str
    factory: Factory
    facts: tuple[str, ...] = ()
    closed_world: bool = False


@dataclass(frozen=True)
class Scene:
    """A named scene file that a simulator can load; ``facts`` hold (or, with ``!``, do
    not hold) when a run starts in it, on top of its simulator's."""

    name: str
    path: str
    simulator: str
    description: str = ""
    facts: tuple[str, ...] = ()


class SimulatorInterface:
    """The methods btuf's engine calls on a simulator instance (documentation only).

    ``tick_period``  simulated seconds between two ticks of the tree (e.g. 1/30).
    ``time``         simulated seconds since the last ``reset``.
    ``reset(scene, seed)``  build the world from a scene file path (``str``) and a seed;
                     raise ``BtufError`` (exit 2) for a bad scene file.
    ``reset(scene, seed, overrides)``  the same with scene fields changed (optional: btuf
                     passes ``overrides`` only when ``--vary``/``--grid``/``--disturb`` give
                     some): ``{path: number, "disturb": [text, ...]}``, e.g.
                     ``{"object.mass": 0.3, "disturb": ["obstacle.appear@2.5"]}``.
    ``variables``    (optional, a class attribute, read without starting the world) the scene
                     fields ``--vary``/``--grid`` may set: ``{path: (low, high, help)}``;
                     without it those options are exit 2.
    ``check_overrides(scene, overrides)``  (optional, a static method) raise ``BtufError``
                     when overrides or disturbances do not fit the scene, before any world
                     starts; without it ``--disturb`` is exit 2.
    ``disturbances`` (optional) the forms of ``--disturb`` it takes, for help and messages.
    ``step()``       advance the world by one ``tick_period``; skills never step it.
    ``snapshot(path)``  write a PNG picture of the scene (optional).
    ``frame(camera, width, height)``  one picture of the world now as ``(width, height, RGB
                     bytes)``, for ``btuf run --video`` (optional; ``cameras``: the views offered).
    ``pictures``     (optional, True when the simulator starts) btuf sets it to False before
                     the first ``reset`` of a command that draws nothing (no window, snapshot or
                     video), so the simulator may leave out what only pictures need.
    ``state()``      a small JSON-able dict of the world as a run left it (optional;
                     ``btuf run --json`` reports it as ``world``).
    ``save()``       the whole world as JSON-able data for a world file (optional, with
                     ``restore``; ``btuf run --world`` and ``btuf world`` need them); its
                     ``bodies`` and ``facts`` entries are what ``btuf world show`` prints.
    ``restore(scene, seed, state)``  rebuild the world from the scene and seed, then put
                     back what ``save()`` returned; ``BtufError`` when it does not fit.
    ``change(setting, value)``  change the world between runs (``btuf world set``;
                     optional, ``changes`` lists the settings offered).
    ``demo_bodies()``, ``demo_sample()``  offer demonstrations (optional; ``btuf run
                     --record-demo``): the free bodies' poses, and one sample of the robot
                     (``t``, ``position``, ``orientation``, ``gripper``, ``joints``; the README's
                     "The demonstration file"; ``facts`` with ``demo_conditions``), asked after
                     every tick the recorded action ran; with ``demo_conditions``, also once
                     right after the reset or restore, before anything moves (``teleop_start``,
                     ``replay_start``, the first tick), for the header's ``world_facts``.
    ``demo_conditions()``  (optional) the condition names every ``demo_sample()`` measures
                     as its ``facts`` (those that hold): the demonstration's facts timeline.
    ``replay_start(sample)``, ``replay(sample, gripper)``  replay a demonstration (optional;
                     ``btuf demo facts``): put the arm at the first sample, then before the
                     ticks up to each sample set its joint targets (inverse kinematics of its
                     hand pose where it has no joints) and open or close the gripper
                     (``"open"`` / ``"close"``).
    ``teleop_start()``, ``teleop(jog, gripper)``  offer teleoperation (optional; ``btuf demo
                     record``): begin a session on the reset world; before each tick move the
                     hand by ``jog`` ({x, y, z} m/s, ``yaw``, ``tilt``, ``roll`` rad/s, world
                     frame) and open or close the gripper (``"open"``, ``"close"`` or None).
    ``teleop_keys()``, ``teleop_text(lines, status)``  the window's side (optional): the
                     key names of btuf_cli/learning/keys.py held now and pressed since the
                     last call; show the key help and the session's status.
    ``learned_skill(doc, **params)``  a behaviour that executes a learned-skill file's data
                     (optional; skills taught with ``btuf teach``).
    ``close()``      release everything; called once, also after errors and in every
                     ``--jobs`` worker process.
    Skills and conditions receive the instance and read or command the world through it.
    """


def hookspecs_module():
    """The module holding the hook specifications (kept separate so plugins import little)."""
    from btuf_cli.plugins import hookspecs

    return hookspecs


__all__ = [
    "API_VERSION",
    "BtufError",
    "Condition",
    "Factory",
    "Param",
    "Scene",
    "Simulator",
    "SimulatorError",
    "Shown",
    "SimulatorInterface",
    "Skill",
    "hookimpl",
]
