"""The cheap paths must decide exactly like the slow ones they replaced.

- The proximity guard prefilters its per-step ``getClosestPoints`` with broadphase
  box queries (world.Guard); after every physics step of whole episodes, the
  unfiltered check (every arm link against every guarded body) must trip at the
  same step, on the same body and link, and never where the filtered one did not.
- Inverse kinematics refines with Newton steps (robot.Panda._newton): a motion's
  per-tick targets and large turns must still be reached to well under a millimetre.
- The benchmark's baseline (bench/bench_engine.py) replays an episode's recorded
  motor commands in a raw loop; that must reproduce the episode exactly.
"""

import importlib.util
import math
import os

import pybullet
import pytest
from py_trees.common import Status

import treekit
from btuf_pybullet import geom, skills
from treekit import OBSTACLE, PICK_PLACE

CHAINED = [treekit.PICK_INSPECT_PLACE[0], treekit.CHAIN_OBSTACLE] + treekit.PICK_INSPECT_PLACE[1:]


class GuardReferee:
    """Checks, after every physics step of the world, the guard's decision against the exact one."""

    def __init__(self, world):
        self.world = world
        self.pending = None  # None: no armed guard in the last step; (): nothing close; (body, point): a trip
        self.steps = self.trips = 0
        self.mismatches = []

    def verify(self, _world=None):
        if self.pending is None:
            return
        exact, self.pending = self.pending or None, None
        got = self.world.guard_trip
        self.steps += 1
        if exact is None:
            if got is not None:
                self.mismatches.append(("tripped, but nothing was that close", got))
            return
        self.trips += 1
        body, pt = exact
        if got is None or (got.body, got.link) != (body, pt[3]):
            self.mismatches.append(("missed", body, pt[3], pt[8], got))


def referee(world, monkeypatch):
    ref = GuardReferee(world)
    original = pybullet.stepSimulation

    def step(physicsClientId=0):
        if physicsClientId == world.client:
            ref.verify()  # the previous step's guard check has run by now
        original(physicsClientId=physicsClientId)
        if physicsClientId == world.client:
            armed = world.guard is not None and world.guard_trip is None
            ref.pending = (world.check_guard_exactly() or ()) if armed else None

    monkeypatch.setattr(pybullet, "stepSimulation", step)
    return ref


@pytest.mark.slow
def test_the_prefiltered_guard_decides_like_the_exact_one_every_step(world, monkeypatch):
    ref = referee(world, monkeypatch)
    cases = [(PICK_PLACE, treekit.PICK_INSPECT_PLACE, 11), (OBSTACLE, treekit.PICK_INSPECT_PLACE, 12),
             (OBSTACLE, CHAINED, 13), (PICK_PLACE, treekit.PICK_INSPECT_PLACE[1:], 14)]
    failures = []
    for scene, actions, seed in cases:
        world.reset(scene, seed)
        root, behaviour = treekit.guided(world, actions)
        result = treekit.run(world, root, behaviour, on_step=ref.verify)
        failures.append(result.failure)
    assert ref.mismatches == []

    class UncheckedReach(skills.ReachObjectWithArm):
        def precondition(self):
            return None  # reach from under the table: the guard must stop it before the table

    world.reset(PICK_PLACE, 15)
    reach = UncheckedReach(world)
    for _ in range(300):
        reach.tick_once()
        if reach.status != Status.RUNNING:
            break
        world.step()
        ref.verify()
    assert reach.status == Status.FAILURE and "of the table" in reach.feedback_message
    assert "obstacle" in failures[1]  # the plain tree was stopped at the obstacle
    assert ref.mismatches == []
    assert ref.trips >= 2 and ref.steps > 10_000


def ik_world(world):
    world.reset(PICK_PLACE, 0)
    robot = world.robot
    home = list(world.scene.robot.home)
    robot.fk(home)
    return robot, home


def test_local_ik_follows_a_straight_line_to_a_tenth_of_a_millimetre(world):
    robot, home = ik_world(world)
    start, orn = robot.fk(home)
    goal = geom.add(start, [0.12, 0.05, -0.15])
    q = home
    worst = (0.0, 0.0)
    for i in range(1, 61):  # 60 ticks, 3.3 mm apart: a descent's per-tick targets
        target = geom.add(start, geom.scale(geom.sub(goal, start), i / 60))
        q, _ = robot.ik_local(target, orn, q)
        pos, reached = robot.fk(q)
        worst = (max(worst[0], geom.norm(geom.sub(pos, target))), max(worst[1], geom.angle_between(reached, orn)))
    assert worst[0] < 2e-4 and worst[1] < 2e-3, worst


def test_ik_reaches_large_turns_exactly(world):
    robot, home = ik_world(world)
    ins = world.scene.inspection
    o0 = geom.top_down(math.pi / 2)
    for turn in (0.0, 1.4, -1.4):  # the inspection's yaw turns: null-space IK alone is centimetres off
        orn = geom.qmul(geom.qaxis((0.0, 0.0, 1.0), turn), o0)
        q, err = robot.ik(ins.position, orn, seed=home, q7_rest=home[6] - turn)
        assert err < 1e-4, (turn, err)
        assert geom.angle_between(robot.fk(q)[1], orn) < 2e-3


@pytest.mark.slow
def test_the_benchmark_baseline_replays_an_episode_exactly(world):
    path = os.path.join(treekit.ROOT, "bench", "bench_engine.py")
    spec = importlib.util.spec_from_file_location("bench_engine", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)

    def episode():
        root, behaviour = treekit.guided(world, treekit.PICK_INSPECT_PLACE)
        return treekit.run(world, root, behaviour)

    world.reset(PICK_PLACE, 2)
    schedule, result, final, commands = bench.record(world, episode)
    assert result.ok and len(schedule) == world.steps and commands >= result.ticks
    world.reset(PICK_PLACE, 2)
    bench.replay(world, schedule)
    assert world.steps == 0  # a raw loop: the world's own step() never ran
    assert bench.world_state(world) == final
