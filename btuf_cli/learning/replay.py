"""Replaying a demonstration recorded elsewhere (``btuf demo facts``) to measure its facts
timeline: the simulator's arm follows the samples through motor control, as a learned
skill moves, and after every sample btuf asks which conditions hold.

The simulator offers it with two optional methods (``SimulatorInterface`` in
btuf_cli/api.py): ``replay_start(sample)`` puts the arm where the demonstration begins
(the one placement; nothing is teleported after it) and ``replay(sample, gripper)``, before
the ticks up to that sample's time, sets the joint targets (from the joints, or from the
hand's pose by inverse kinematics where a sample has none) and opens or closes the gripper.
The gripper's open and closed phases are `btuf teach`'s events.
"""

from __future__ import annotations

from btuf_cli.errors import BtufError

NEEDED = ("replay_start", "replay", "demo_sample", "demo_conditions")
EPSILON = 1e-9


def require(sim, name: str) -> None:
    for method in NEEDED:
        if not callable(getattr(sim, method, None)):
            raise BtufError(f"the simulator {name!r} cannot replay a demonstration (it has no {method} method)")


def _sample(s) -> dict:
    return {"t": s.t, "position": list(s.position), "orientation": list(s.orientation), "gripper": s.gripper,
            "joints": list(s.joints)}


def replay(sim, demo) -> list[dict]:
    """The demonstration's samples, each with the facts measured after the replay reached it."""
    from btuf_cli.learning.teach import gripper_events

    events = gripper_events(demo)
    t0 = demo.samples[0].t
    first = _sample(demo.samples[0])
    sim.replay_start(first)
    start = sim.time
    out = [{**first, "facts": sim.demo_sample()["facts"]}]
    upcoming = list(events)
    gripper = upcoming.pop(0)["action"]
    for s in demo.samples[1:]:
        while upcoming and upcoming[0]["t"] <= s.t - t0 + EPSILON:
            gripper = upcoming.pop(0)["action"]
        row = _sample(s)
        sim.replay(row, gripper)
        while sim.time - start < s.t - t0 - EPSILON:
            sim.step()
        out.append({**row, "facts": sim.demo_sample()["facts"]})
    return out


def measured(registry, shown, simulator: str, scene: tuple, seed: int, saved=None, world: str | None = None,
             no_plugins: bool = False) -> tuple[dict, list[dict]]:
    """``shown`` replayed in a new world of ``scene`` (name, path) and ``seed``, or in the world
    file ``saved`` (read from ``world``): the header and samples of the demonstration with its
    facts timeline, ``world_facts`` measured before the replay placed the arm."""
    from btuf_cli.learning import timeline
    from btuf_cli.running import world as worlds
    from btuf_cli.running.episodes import make_world, release

    name, scene_path = scene
    sim = make_world(registry, simulator, False)
    try:
        require(sim, simulator)
        if saved is not None:
            worlds.require(sim, simulator)
        worlds.begin(sim, saved, scene_path, seed, world, no_plugins)
        began = timeline.holding(sim)  # before the replay places the arm at the first sample
        samples = replay(sim, shown)
        conditions = sorted(sim.demo_conditions())
    finally:
        release(sim)
    header = {k: v for k, v in shown.header.items() if k not in ("format", "version", "vary")}
    where = f"scene {name}, seed {seed}" + (f", world {world}" if world is not None else "")
    was = f" (recorded in scene {header['scene']})" if header.get("scene") not in (None, name) else ""
    source = header.get("source") if isinstance(header.get("source"), str) else "a demonstration"
    # The timeline belongs to the world it was measured in: the header names that one (not varied).
    header.update(scene=name, seed=seed, conditions=conditions, world_facts=began,
                  source=f"{source}{was}; facts measured by btuf demo facts in {where}")
    return header, samples
