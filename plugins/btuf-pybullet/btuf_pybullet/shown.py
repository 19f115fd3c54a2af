"""How the skills' parameters show in a demonstration (``Param.shown``, btuf_cli.api 1.1):
`btuf learn` fits them from the segment a skill explains.

Pure Python on the samples (the hand's pose, the gripper, the facts timeline): no physics,
nothing imported. The object moves with the hand while it is held, so the hand's motion
between grasp and release is the object's. Values are rounded to the centimetre, the
precision a person shows by hand; one equal to the default is left out of the tree.
"""

from __future__ import annotations

GRASPED = "ObjectGraspedWithGripper"
STILL = 0.0005   # m per sample (1.5 cm/s at 30 Hz): the hand no longer rises
LEAST_LIFT = 0.06  # m: clearly above ObjectLiftedFromTable's 5 cm


def _cm(value: float) -> float:
    return round(value * 100) / 100 + 0.0  # + 0.0: no -0.0 in a tree file


def _grasped_since(samples, index: int) -> int | None:
    """The sample at which the grasp that holds at ``index`` began (None: none holds)."""
    if GRASPED not in samples[index].facts:
        return None
    while index > 0 and GRASPED in samples[index - 1].facts:
        index -= 1
    return index


def lift_height(segment) -> float | None:
    """LiftObjectFromTableWithArm's ``height``: how far the hand rose from the grasp to the
    top of the lift (where it stops rising, after the object counts as lifted)."""
    samples = segment.samples
    grasp = _grasped_since(samples, segment.end)
    if grasp is None:
        return None
    top = segment.end
    while top + 1 < len(samples) and samples[top + 1].position[2] - samples[top].position[2] > STILL:
        top += 1
    return _cm(max(LEAST_LIFT, samples[top].position[2] - samples[grasp].position[2]))


def _released(segment) -> tuple[int, int] | None:
    """(the grasp's first sample, its last) for the grasp the segment's place let go."""
    samples = segment.samples
    last = segment.end
    while last >= segment.start and GRASPED not in samples[last].facts:
        last -= 1
    if last < segment.start:
        return None
    return _grasped_since(samples, last), last


def _place_offset(segment, axis: int) -> float | None:
    held = _released(segment)
    if held is None:
        return None
    picked, released = held
    return _cm(segment.samples[released].position[axis] - segment.samples[picked].position[axis])


def place_dx(segment) -> float | None:
    """PlaceObjectOnTable's ``dx``: where the hand let go, away from the robot, from where it grasped."""
    return _place_offset(segment, 0)


def place_dy(segment) -> float | None:
    """PlaceObjectOnTable's ``dy``: the same sideways."""
    return _place_offset(segment, 1)
