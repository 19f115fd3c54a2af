"""Acceptance: seeded, randomized episodes of the thesis's trees in real physics.

Trees are built as btuf compiles the guided structure (treekit.py) and ticked
by the engine's loop; success is judged by the behaviour sequence.
"""

import struct
import zlib

import pytest

import treekit
from btuf_pybullet import geom
from btuf_testing import episode_counts
from treekit import OBSTACLE, PICK_PLACE

pytestmark = pytest.mark.slow

SEEDS = range(100, 120)
CHAINED = [treekit.PICK_INSPECT_PLACE[0], treekit.CHAIN_OBSTACLE] + treekit.PICK_INSPECT_PLACE[1:]


def episode(world, scene, seed, actions, **kw):
    world.reset(scene, seed)
    root, behaviour = treekit.guided(world, actions)
    return treekit.run(world, root, behaviour, **kw)


def rate(results):
    return sum(r.ok for r in results) / len(results)


@pytest.mark.parametrize("episodes", episode_counts())
def test_pick_inspect_place_succeeds_on_pick_place(world, episodes):
    results = [episode(world, PICK_PLACE, s, treekit.PICK_INSPECT_PLACE) for s in SEEDS[:episodes]]
    assert rate(results) >= 0.95, [r.failure for r in results if not r.ok]
    assert all(r.status.value == "SUCCESS" for r in results if r.ok)


@pytest.mark.parametrize("episodes", episode_counts())
def test_the_obstacle_blocks_the_plain_tree_safely(world, episodes):
    failures = 0
    for seed in SEEDS[:episodes]:
        world.reset(OBSTACLE, seed)
        start = world.object_pose(world.obstacle)[0]
        root, behaviour = treekit.guided(world, treekit.PICK_INSPECT_PLACE)
        deepest = []
        result = treekit.run(world, root, behaviour,
                             on_step=lambda w: deepest.append(w.closest(w.robot.body, w.obstacle, 0.05)))
        moved = geom.norm(geom.sub(world.object_pose(world.obstacle)[0], start))
        assert moved < 0.01, (seed, moved)
        assert min(deepest) > -0.001, (seed, min(deepest))  # never pressed into it
        if not result.ok:
            failures += 1
            assert result.failure.startswith("ReachObjectWithArm") and "obstacle" in result.failure
            assert result.status.value == "FAILURE"  # the reset Idler ran, and the run still reads as failed
    assert failures / episodes >= 0.95


@pytest.mark.parametrize("episodes", episode_counts())
@pytest.mark.parametrize("scene", [PICK_PLACE, OBSTACLE], ids=["pick_place", "pick_place_obstacle"])
def test_the_chained_obstacle_branch_succeeds_on_both_scenes(world, scene, episodes):
    results = [episode(world, scene, s, CHAINED) for s in SEEDS[:episodes]]
    assert rate(results) >= 0.95, [r.failure for r in results if not r.ok]


@pytest.mark.parametrize("episodes", episode_counts())
def test_remove_obstacle_as_a_plain_action_also_repairs_the_tree(world, episodes):
    actions = [treekit.PICK_INSPECT_PLACE[0], "RemoveObstacleWithGripper"] + treekit.PICK_INSPECT_PLACE[1:]
    results = [episode(world, OBSTACLE, s, actions) for s in SEEDS[:episodes]]
    assert all(r.ok for r in results), [r.failure for r in results]


def test_reaching_before_freeing_the_arm_fails_without_touching_the_table(world):
    actions = treekit.PICK_INSPECT_PLACE[1:]  # no FreeArmFromUnderneathTable
    for seed in SEEDS[:5]:
        closest = []
        result = episode(world, PICK_PLACE, seed, actions,
                         on_step=lambda w: closest.append(w.closest(w.robot.body, w.table, 0.1)))
        assert not result.ok and "refused" in result.failure and "under the table" in result.failure
        assert min(closest, default=0.1) > 0.0


def test_same_seed_same_outcome_and_tick_count(world):
    for scene, actions in ((PICK_PLACE, treekit.PICK_INSPECT_PLACE), (OBSTACLE, CHAINED)):
        a = episode(world, scene, 7, actions)
        pose_a = world.object_pose()[0]
        b = episode(world, scene, 7, actions)
        pose_b = world.object_pose()[0]
        assert (a.ok, a.ticks, a.log) == (b.ok, b.ticks, b.log)
        assert pose_a == pose_b
        c = episode(world, scene, 8, actions)
        assert world.object_pose()[0] != pose_a  # the seed does move things
        assert c.ok


def test_repeating_a_successful_tree_works_from_the_new_state(world):
    world.reset(OBSTACLE, 3)
    root, behaviour = treekit.guided(world, CHAINED, goals=())
    runs = [treekit.run(world, root, behaviour) for _ in range(2)]
    assert all(r.ok for r in runs), [r.failure for r in runs]
    assert runs[1].ticks < runs[0].ticks  # the arm starts free and the obstacle is gone
    # With the goal condition the next run succeeds at once (the thesis's subtask 3).
    root, behaviour = treekit.guided(world, CHAINED)
    again = treekit.run(world, root, behaviour)
    assert again.ok and again.ticks == 1
    assert geom.hdist(world.object_pose()[0], world.object_start) < 0.03


def test_snapshot_writes_a_decodable_png(world, tmp_path):
    world.reset(OBSTACLE, 4)
    path = tmp_path / "scene.png"
    world.snapshot(str(path))
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    assert (width, height) == (640, 480)
    idat = data.index(b"IDAT")
    (length,) = struct.unpack(">I", data[idat - 4:idat])
    raw = zlib.decompress(data[idat + 4:idat + 4 + length])
    assert len(raw) == height * (width * 3 + 1) and len(set(raw)) > 50  # a picture, not a blank
