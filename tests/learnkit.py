"""Demonstrations written by hand for `btuf learn` tests: phases of fixed facts while the
hand moves in a straight line, as JSON Lines in btuf's demonstration format (no physics)."""

from __future__ import annotations

import json
from pathlib import Path

CONDITIONS = sorted(["ArmBlockedByTable", "ObjectGraspedWithGripper", "ObjectInspectedWhileLiftedFromTable",
                     "ObjectLiftedFromTable", "ObjectPlacedOnTable", "ObjectReachedWithArm", "ObstacleRemoved"])
DOWN = [1.0, 0.0, 0.0, 0.0]  # the hand points down
HOME = (0.35, 0.0, 0.85)
CUBE = (0.48, 0.03, 0.65)
UP = (0.48, 0.03, 0.85)
CAMERA = (0.40, 0.0, 0.85)

R, G, L, I, P, O = ("ObjectReachedWithArm", "ObjectGraspedWithGripper", "ObjectLiftedFromTable",
                    "ObjectInspectedWhileLiftedFromTable", "ObjectPlacedOnTable", "ObstacleRemoved")

#: pick, inspect, place with the obstacle out of the way: (seconds, facts, hand from, hand to, gripper)
PICK_INSPECT_PLACE = [
    (1.0, {O}, HOME, HOME, 0.08),
    (1.0, {O}, HOME, CUBE, 0.08),
    (0.5, {O, R}, CUBE, CUBE, 0.08),
    (0.5, {O, R, G}, CUBE, CUBE, 0.05),
    (0.1, {O, R, G}, CUBE, (0.48, 0.03, 0.70), 0.05),
    (0.6, {O, R, G, L}, (0.48, 0.03, 0.70), UP, 0.05),  # the lift's top: 20 cm above the grasp
    (1.0, {O, R, G, L}, UP, CAMERA, 0.05),
    (2.0, {O, R, G, L, I}, CAMERA, CAMERA, 0.05),  # the hand stays around the object it holds
    (1.0, {O, R, G, L, I}, CAMERA, (0.48, 0.03, 0.70), 0.05),
    (0.5, {O, R, G, I}, (0.48, 0.03, 0.70), CUBE, 0.05),
    (0.5, {O, R, I, P}, CUBE, CUBE, 0.08),
    (1.0, {O, I, P}, CUBE, UP, 0.08),
]
#: the obstacle pushed aside first
PUSH = [(1.0, set(), HOME, HOME, 0.08), (1.5, set(), HOME, (0.40, 0.10, 0.70), 0.0), (1.0, {O}, (0.40, 0.10, 0.70), HOME, 0.0)]


def samples(phases, dt: float = 1 / 30) -> list[dict]:
    out, t = [], 0.0
    for seconds, facts, start, end, gripper in phases:
        n = max(1, round(seconds / dt))
        for k in range(n):
            f = (k + 1) / n
            out.append({"t": round(t, 6), "position": [a + (b - a) * f for a, b in zip(start, end)],
                        "orientation": DOWN, "gripper": gripper, "joints": [], "facts": sorted(facts)})
            t += dt
    return out


def write(path: Path, phases, scene: str = "pick_place", world_facts=None, **header) -> Path:
    head = {"format": "btuf-demo", "version": 1, "simulator": "pybullet", "scene": scene, "seed": 0,
            "conditions": CONDITIONS,
            "bodies": {"object": {"position": list(CUBE), "orientation": [0, 0, 0, 1]}}, **header}
    if world_facts is not None:
        head["world_facts"] = sorted(world_facts)
    lines = [json.dumps(head)] + [json.dumps(s) for s in samples(phases)]
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)
