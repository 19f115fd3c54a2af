"""What btuf learns from demonstrations: each one segmented and explained, the goal, and
the merged plan of actions. The ``btuf learn`` command reads the files and writes the
results; this module only reasons."""

from __future__ import annotations

from dataclasses import dataclass, field

from btuf_cli.errors import BtufError
from btuf_cli.treelearning import explain, fitting, plan, segments


@dataclass
class Shown:
    """One demonstration as learned: its samples (facts smoothed) and explained segments."""

    demo: object
    samples: tuple
    segments: list
    start: dict  # fact → bool where the world began (measured, else the scene's declared facts)


@dataclass
class Lesson:
    simulator: str
    scene: str | None
    skills: list  # explain.Candidate: the simulator's skills, in the plugins' order
    shown: list
    goal: list = field(default_factory=list)
    conditions: list = field(default_factory=list)  # the guided goal's conditions
    items: list = field(default_factory=list)  # plan.Item, in order

    @property
    def unexplained(self) -> list:
        return [(s, seg) for s in self.shown for seg in s.segments if seg.chosen is None]


def origin(demos: list, scene: str | None) -> tuple[str, str | None]:
    """The one simulator and scene every demonstration was recorded in (BtufError otherwise)."""
    simulators = {d.header.get("simulator", "pybullet") for d in demos}
    if len(simulators) > 1:
        raise BtufError(f"the demonstrations come from different simulators ({', '.join(sorted(map(str, simulators)))})")
    scenes = {d.header.get("scene") for d in demos} - {None}
    if len(scenes) > 1:
        raise BtufError(f"the demonstrations come from different scenes ({', '.join(sorted(scenes))}): learn from "
                        f"demonstrations of one scene")
    recorded = scenes.pop() if scenes else None
    if scene is not None and recorded is not None and scene != recorded:
        raise BtufError(f"--scene {scene}: the demonstrations were recorded in scene {recorded}")
    return simulators.pop(), scene or recorded


def world_start(demo, declared: dict) -> dict:
    """fact → bool as the world began: what the recording measured there (header
    ``world_facts``), and the scene's declared start facts for the rest."""
    start = {fact: value == "T" for fact, value in declared.items() if value in ("T", "F")}
    if demo.world_facts is not None:
        start.update({name: name in demo.world_facts for name in demo.conditions})
    return start


def study(demos: list, registry, simulator: str, scene: str | None, declared: dict) -> Lesson:
    """Segment and explain every demonstration (``conclude`` plans from the lesson)."""
    skills = explain.candidates(registry, simulator)
    lesson = Lesson(simulator, scene, skills, [])
    for demo in demos:
        samples = segments.smoothed(demo)
        cuts = segments.changes(samples)
        if not cuts:
            raise BtufError(f"{demo.where}: no fact changes in the demonstration (nothing was shown)")
        found = explain.segment(samples, cuts, skills, frozenset(demo.conditions))
        for seg in found:
            if seg.chosen is not None:
                seg.params = fitting.fitted(registry, seg.chosen, samples, seg, demo.bodies)
        lesson.shown.append(Shown(demo, samples, found, world_start(demo, declared)))
    return lesson


def conclude(lesson: Lesson, given_goal: list[str]) -> Lesson:
    """The goal, and the plan: each demonstration's actions with their prerequisites, merged."""
    triples = [(s.demo, s.samples, s.segments) for s in lesson.shown]
    lesson.goal = plan.goal_facts(triples, given_goal)
    plans = [plan.with_prerequisites(lesson.skills, plan.steps_of(s.segments, lesson.goal), s.start)
             for s in lesson.shown]
    lesson.items = plan.merge(plans)
    lesson.conditions = plan.goal_conditions(lesson.items, lesson.goal)
    return lesson
