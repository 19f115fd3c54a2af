"""Each skill and condition on its own: refusals, immediate successes, resumption, blackboard."""

import pybullet as p
import pytest
from py_trees.common import Status

import treekit
from btuf_pybullet import board, conditions, skills, state
from treekit import OBSTACLE, PICK_PLACE

pytestmark = pytest.mark.slow


def tick_once(world, behaviour):
    behaviour.tick_once()
    return behaviour.status


def check(world, name):
    c = getattr(conditions, name)(world)
    c.tick_once()
    assert c.status in (Status.SUCCESS, Status.FAILURE)
    return c.status == Status.SUCCESS


def free(world):
    status, _ = treekit.tick_until_done(world, skills.FreeArmFromUnderneathTable(world))
    assert status == Status.SUCCESS


def test_conditions_in_the_start_state(world):
    world.reset(PICK_PLACE, 1)
    assert check(world, "ArmBlockedByTable")
    assert not check(world, "ObjectReachedWithArm")
    assert not check(world, "ObjectGraspedWithGripper")
    assert not check(world, "ObjectLiftedFromTable")
    assert not check(world, "ObjectInspectedWhileLiftedFromTable")
    assert not check(world, "ObjectPlacedOnTable")  # it lies on the table, but nothing placed it
    assert check(world, "ObstacleRemoved")  # there is none
    world.reset(OBSTACLE, 1)
    c = conditions.ObstacleRemoved(world)
    c.tick_once()
    assert c.status == Status.FAILURE and "cm from the object" in c.feedback_message


def test_idler_and_free_arm_succeed_at_once_when_nothing_is_to_do(world):
    world.reset(PICK_PLACE, 2)
    assert tick_once(world, skills.Idler(world)) == Status.SUCCESS  # tucked is the start (rest) pose
    free(world)
    assert not check(world, "ArmBlockedByTable")
    assert board.read(board.ARM_FREE) is True
    assert board.read("FreeArmFromUnderneathTable") == "SUCCESS"
    for _ in range(15):
        world.step()
    assert tick_once(world, skills.FreeArmFromUnderneathTable(world)) == Status.SUCCESS
    assert tick_once(world, skills.Idler(world)) == Status.SUCCESS  # at home


def test_reach_refuses_while_the_arm_is_under_the_table(world):
    world.reset(PICK_PLACE, 3)
    q0 = world.robot.q()
    reach = skills.ReachObjectWithArm(world)
    assert tick_once(world, reach) == Status.FAILURE
    assert "refused" in reach.feedback_message and "under the table" in reach.feedback_message
    assert board.read("ReachObjectWithArm") == "FAILURE"
    world.step()
    assert state.at_joints(world, q0, 0.01)


def test_the_proximity_guard_stops_an_unchecked_reach_before_the_table(world):
    class UncheckedReach(skills.ReachObjectWithArm):
        def precondition(self):
            return None  # pretend the safety variable was set: the guard must still save the arm

    world.reset(PICK_PLACE, 3)
    reach, closest, touched = UncheckedReach(world), [], []
    for _ in range(300):
        reach.tick_once()
        if reach.status != Status.RUNNING:
            break
        world.step()
        closest.append(world.closest(world.robot.body, world.table, 0.1))
        touched.append(world.contact_force(world.table))
    assert reach.status == Status.FAILURE and "of the table" in reach.feedback_message
    assert min(closest) > 0.0 and touched.count(None) == len(touched)


def test_grasp_fails_when_the_fingers_close_on_nothing(world):
    world.reset(PICK_PLACE, 4)
    free(world)
    grasp = skills.GraspObjectWithGripper(world)
    status, _ = treekit.tick_until_done(world, grasp)
    assert status == Status.FAILURE and "closed on nothing" in grasp.feedback_message


@pytest.mark.parametrize("name", ["LiftObjectFromTableWithArm", "InspectObjectWhileLiftedFromTable",
                                  "PlaceObjectOnTable", "PlaceObjectFurtherAwayOnTable"])
def test_skills_that_need_the_object_in_hand_refuse_without_it(world, name):
    world.reset(PICK_PLACE, 5)
    skill = getattr(skills, name)(world)
    assert tick_once(world, skill) == Status.FAILURE
    assert "refused" in skill.feedback_message


def test_remove_obstacle_succeeds_at_once_without_an_obstacle(world):
    world.reset(PICK_PLACE, 6)
    free(world)
    assert tick_once(world, skills.RemoveObstacleWithGripper(world)) == Status.SUCCESS


def test_a_preempted_skill_resumes_from_where_the_arm_is(world):
    world.reset(PICK_PLACE, 7)
    _, fresh = treekit.tick_until_done(world, skills.FreeArmFromUnderneathTable(world))
    world.reset(PICK_PLACE, 7)
    first = skills.FreeArmFromUnderneathTable(world)
    for _ in range(fresh // 2):
        first.tick_once()
        world.step()
    first.stop(Status.INVALID)  # pre-empted: holds position
    q_held = world.robot.q()
    for _ in range(10):
        world.step()
    assert state.at_joints(world, q_held, 0.05)
    status, rest = treekit.tick_until_done(world, skills.FreeArmFromUnderneathTable(world))
    assert status == Status.SUCCESS and rest < fresh - fresh // 4

    reach = skills.ReachObjectWithArm(world)
    _, fresh_reach = treekit.tick_until_done(world, reach)
    assert reach.status == Status.SUCCESS


def test_reach_resumed_mid_descent_does_not_start_over(world):
    world.reset(PICK_PLACE, 8)
    free(world)
    full = skills.ReachObjectWithArm(world)
    status, fresh = treekit.tick_until_done(world, full)
    assert status == Status.SUCCESS
    world.reset(PICK_PLACE, 8)
    free(world)
    part = skills.ReachObjectWithArm(world)
    for _ in range(fresh - 10):
        part.tick_once()
        world.step()
    part.stop(Status.INVALID)
    status, rest = treekit.tick_until_done(world, skills.ReachObjectWithArm(world))
    assert status == Status.SUCCESS and rest < fresh // 2


def test_held_by_friction_and_history_on_the_blackboard(world):
    world.reset(PICK_PLACE, 9)
    root, behaviour = treekit.guided(world, treekit.PICK_INSPECT_PLACE)
    lifted_constraints = []

    def watch(w):
        if state.object_lifted(w) is None:
            lifted_constraints.append(p.getNumConstraints(physicsClientId=w.client))

    result = treekit.run(world, root, behaviour, on_step=watch)
    assert result.ok, result.failure
    assert lifted_constraints and set(lifted_constraints) == {1}  # only the finger gear
    for name in treekit.PICK_INSPECT_PLACE[:-1] + ["Idler"]:
        assert board.read(name) == "SUCCESS", name
    # The goal holds once the cube is let go on the table: the goal check pre-empts the place's retreat.
    assert board.read("PlaceObjectOnTable") is None
    assert [entry[2] for entry in result.log if entry[1] == "PlaceObjectOnTable"] == ["INVALID"]
    assert len(board.read(board.INSPECTED_FACES)) >= 3 and board.read(board.OBJECT_PLACED) is True
    assert check(world, "ObjectPlacedOnTable") and check(world, "ObjectInspectedWhileLiftedFromTable")
    world.reset(PICK_PLACE, 9)
    assert board.read("PlaceObjectOnTable") is None and not check(world, "ObjectPlacedOnTable")


def test_lifted_holds_from_the_lift_until_the_place(world):
    world.reset(PICK_PLACE, 4)
    for name in ("FreeArmFromUnderneathTable", "ReachObjectWithArm", "GraspObjectWithGripper"):
        assert treekit.tick_until_done(world, getattr(skills, name)(world))[0] == Status.SUCCESS, name
    assert check(world, "ObjectGraspedWithGripper") and not check(world, "ObjectLiftedFromTable")  # held, on the table
    lift = skills.LiftObjectFromTableWithArm(world, height=0.04)  # below LIFTED: not yet lifted
    assert treekit.tick_until_done(world, lift)[0] == Status.SUCCESS and not check(world, "ObjectLiftedFromTable")
    assert treekit.tick_until_done(world, skills.LiftObjectFromTableWithArm(world))[0] == Status.SUCCESS
    assert check(world, "ObjectLiftedFromTable")
    assert state.object_bottom(world) - world.table_top >= state.LIFTED
    assert treekit.tick_until_done(world, skills.PlaceObjectOnTable(world))[0] == Status.SUCCESS
    assert not check(world, "ObjectLiftedFromTable") and check(world, "ObjectPlacedOnTable")


def test_place_further_away_moves_the_object_by_dx(world):
    world.reset(PICK_PLACE, 10)
    actions = treekit.PICK_INSPECT_PLACE[:-1] + ["PlaceObjectFurtherAwayOnTable"]
    start = world.object_pose()[0]
    root, behaviour = treekit.guided(world, actions)
    result = treekit.run(world, root, behaviour)
    assert result.ok, result.failure
    end = world.object_pose()[0]
    assert abs(end[0] - start[0] - 0.10) < 0.02 and abs(end[1] - start[1]) < 0.02


def test_a_stopped_skill_leaves_the_arm_to_the_skill_that_took_over(world):
    world.reset(PICK_PLACE, 11)
    old = skills.FreeArmFromUnderneathTable(world)
    for _ in range(20):
        old.tick_once()
        world.step()
    new = skills.FreeArmFromUnderneathTable(world)
    new.tick_once()  # a higher-priority branch starts first, then py_trees stops the old one
    target = list(world.robot.target)
    old.stop(Status.INVALID)
    assert world.active_skill is new and world.guard is not None
    assert world.robot.target == target
    status, _ = treekit.tick_until_done(world, new)
    assert status == Status.SUCCESS


def test_world_errors_are_single_lines_and_the_world_recovers(world, tmp_path):
    from btuf_cli.api import BtufError, SimulatorError
    from btuf_pybullet.world import World

    bad = tmp_path / "big_cube.toml"
    bad.write_text(open(PICK_PLACE, encoding="utf-8").read().replace("size = 0.05", "size = 0.08", 1))
    with pytest.raises(BtufError, match=r"^big_cube.toml: object.size = 0.08 but cube_small.urdf is 0.05"):
        world.reset(str(bad), 0)
    with pytest.raises(SimulatorError, match="step before reset"):
        world.step()
    world.reset(PICK_PLACE, 0)
    world.step()
    assert world.steps == 8 and abs(world.time - 1 / 30) < 1e-12
    with pytest.raises(BtufError, match="unknown option"):
        World(colour="red")


def _tilt_degrees(world) -> float:
    """How far the cube is from lying on a face (degrees between its nearest axis and the vertical)."""
    import math

    m = p.getMatrixFromQuaternion(world.object_pose()[1])
    return math.degrees(math.acos(min(1.0, max(abs(m[6]), abs(m[7]), abs(m[8])))))


def test_settle_waits_for_a_cube_toppling_over_an_edge_until_it_lies_flat(world):
    """Stood on an edge 3 degrees short of balance, the cube is still at first and its centre
    barely moves as it falls back; a settle that looked at the centre's speed alone ended at
    once, and a reach planned then aimed beside the cube."""
    import math

    from btuf_pybullet.motion import Settle, lies_still

    world.reset(PICK_PLACE, 0)
    (x, y, _), _ = world.object_pose()
    theta, half = math.radians(42.0), world.object_size / 2
    z = world.table_top + half * (math.cos(theta) + math.sin(theta))
    p.resetBasePositionAndOrientation(world.object, [x, y, z], p.getQuaternionFromEuler([0, theta, 0]),
                                      physicsClientId=world.client)
    assert lies_still(world, world.object) and _tilt_degrees(world) > 40
    settle, ticks, tilts, centre_speeds = Settle(world.object), 0, [], []
    settle.start(world)
    while settle.update(world) is None:
        world.step()
        ticks += 1
        tilts.append(_tilt_degrees(world))
        centre_speeds.append(world.body_speed(world.object))
    assert ticks > 6 and max(tilts) > 30 and _tilt_degrees(world) < 1.0
    assert min(centre_speeds[:3]) < 0.02  # what the old settle saw: a centre that hardly moved


def test_each_skill_declares_truthfully_whether_it_skips_itself_where_its_goal_holds(world):
    """skips_when_achieved, skill by skill, along one pick-inspect-place: with the skill's goal
    holding, a skill that declares it succeeds on its first tick and leaves the facts it may
    undo as they were; one that does not declare it (Inspect, the Places) would act again."""
    from btuf_pybullet.plugin import SKILLS

    declared = {s.name: s for s in SKILLS}

    def facts_now():
        return {name: check(world, name) for name in ("ObjectReachedWithArm", "ObjectGraspedWithGripper",
                                                      "ObjectLiftedFromTable", "ObjectPlacedOnTable",
                                                      "ObstacleRemoved")}

    def again(name):
        """Run ``name`` once more with its goal holding, and check what it declares."""
        skill = getattr(skills, name)(world)
        goals = [g.lstrip("!") for g in declared[name].achieves]
        assert all(check(world, g) != declared[name].achieves[i].startswith("!") for i, g in enumerate(goals)), name
        if not declared[name].skips_when_achieved:
            assert not skill.done_already(), f"{name} skips itself but does not declare it"
            return
        before = facts_now()
        assert tick_once(world, skill) == Status.SUCCESS, (name, skill.feedback_message)
        undone = [f for f in declared[name].violates if before.get(f) and not facts_now()[f]]
        assert not undone, (name, undone)

    def done(name, **params):
        status, _ = treekit.tick_until_done(world, getattr(skills, name)(world, **params))
        assert status == Status.SUCCESS, name

    world.reset(PICK_PLACE, 4)
    done("FreeArmFromUnderneathTable")
    again("FreeArmFromUnderneathTable")
    done("ReachObjectWithArm")
    again("ReachObjectWithArm")
    again("RemoveObstacleWithGripper")  # no obstacle: it does nothing, and the reach stays
    done("GraspObjectWithGripper")
    again("GraspObjectWithGripper")
    done("LiftObjectFromTableWithArm")
    again("LiftObjectFromTableWithArm")
    done("InspectObjectWhileLiftedFromTable")
    again("InspectObjectWhileLiftedFromTable")
    done("PlaceObjectOnTable")
    again("PlaceObjectOnTable")
    again("PlaceObjectFurtherAwayOnTable")
    assert {n for n, s in declared.items() if s.skips_when_achieved} | {"InspectObjectWhileLiftedFromTable",
            "PlaceObjectOnTable", "PlaceObjectFurtherAwayOnTable", "Idler"} == set(declared)
