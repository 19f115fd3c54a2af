"""The Franka Panda: loading, inverse kinematics, joint and gripper commands.

Motions are position-controlled joint targets; nothing here resets a joint of
the physics body during a run. IK runs on a second DIRECT client with its own
Panda, so ``resetJointState`` for IK seeding never touches the simulated arm.

Internal to btuf-pybullet: other plugins' skills use btuf_pybullet.api, which re-exports what is public.
"""

from __future__ import annotations

import math

import numpy as np

from . import geom
from .quiet_pybullet import p

ARM = tuple(range(7))
FINGERS = (9, 10)
HAND = 8
EE = 11  # panda_grasptarget, between the finger pads
LOWER = [-2.9671, -1.8326, -2.9671, -3.1416, -2.9671, -0.0873, -2.9671]
UPPER = [2.9671, 1.8326, 2.9671, 0.0, 2.9671, 3.8223, 2.9671]
FORCES = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
POSITION_GAIN = 0.3
FINGER_OPEN = 0.04
NEWTON_LOCAL = 4          # Newton steps at most per ik_local call (one, for a motion's next target)
NEWTON_REFINE = 6         # ... after the null-space IK, to remove its bias
NEWTON_NEAR = 0.006       # m: from this close one Newton step is enough
NEWTON_NEAR_ANGLE = 0.02  # rad: ... and from this small an orientation error
NEWTON_DAMPING = 1e-4     # damped least squares: keeps steps bounded near singular poses
NEWTON_MAX_STEP = 0.3     # rad: the largest joint change of one Newton step
_ZEROS = [0.0] * 9        # joint velocities and accelerations for calculateJacobian (7 arm + 2 fingers)
_EYE6 = np.eye(6)


def _ik_rest(q7: float) -> list[float]:
    return [0.0, -0.3, 0.0, -1.9, 0.0, 1.6, q7]


class Panda:
    """One Panda in the physics client plus its IK twin.

    Public (``btuf_pybullet.api``, API 1): ``body`` (its PyBullet id), :meth:`q` and
    :meth:`qd` (the 7 arm joints), :meth:`fingers` and :meth:`finger_speed`, :meth:`ee`
    (the grasp point between the finger pads and the hand's orientation), :meth:`fk`,
    :meth:`ik`, :meth:`command`, :meth:`hold`, :meth:`grip`, :meth:`pointing_down`,
    :meth:`link_aabb`, and ``target`` (the last joint targets). Links: 0-6 the arm,
    8 the hand, 9 and 10 the fingers, 11 the grasp point. Motions are joint position
    targets; a skill never resets a joint.
    """

    def __init__(self, client: int, ik_client: int, urdf: str, base, grip_force: float, visuals: bool = True):
        self.client = client
        self.ik_client = ik_client
        self.grip_force = grip_force
        # Parsing the visual meshes is most of a Panda's load (about 0.25 s the first time in
        # a process, against 20 ms without them), so a world no one draws, and the IK twin,
        # load none: they play no part in the physics.
        flags = p.URDF_ENABLE_CACHED_GRAPHICS_SHAPES if visuals else p.URDF_IGNORE_VISUAL_SHAPES
        self.body = p.loadURDF(urdf, base, useFixedBase=True, flags=flags, physicsClientId=client)
        self.ik_body = p.loadURDF(urdf, base, useFixedBase=True, flags=p.URDF_IGNORE_VISUAL_SHAPES,
                                  physicsClientId=ik_client)
        # Couple the fingers so a held object stays centred (see PYBULLET_NOTES: gear constraint).
        gear = p.createConstraint(
            self.body, FINGERS[0], self.body, FINGERS[1], p.JOINT_GEAR, [1, 0, 0], [0, 0, 0], [0, 0, 0],
            physicsClientId=client,
        )
        p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=client)
        for link in FINGERS:
            p.changeDynamics(self.body, link, lateralFriction=1.0, physicsClientId=client)
        self.target = [0.0] * 7
        self.finger_target = FINGER_OPEN

    # -- set-up (only during World.reset) ---------------------------------
    def place_joints(self, q, fingers: float):
        """Put the arm in a pose at reset time and hold it there."""
        for i, v in enumerate(q):
            p.resetJointState(self.body, i, v, physicsClientId=self.client)
        for j in FINGERS:
            p.resetJointState(self.body, j, fingers, physicsClientId=self.client)
        self.command(list(q))
        self.grip(fingers)

    # -- state ------------------------------------------------------------
    def q(self) -> list[float]:
        """The 7 arm joints' positions (rad)."""
        return [s[0] for s in p.getJointStates(self.body, ARM, physicsClientId=self.client)]

    def qd(self) -> list[float]:
        """The 7 arm joints' velocities (rad/s)."""
        return [s[1] for s in p.getJointStates(self.body, ARM, physicsClientId=self.client)]

    def fingers(self) -> tuple[float, float]:
        """Each finger's opening (0 closed .. FINGER_OPEN = 0.04 m)."""
        s = p.getJointStates(self.body, FINGERS, physicsClientId=self.client)
        return s[0][0], s[1][0]

    def finger_speed(self) -> float:
        """The faster finger's speed (m/s): near 0 once a grip has closed on something."""
        s = p.getJointStates(self.body, FINGERS, physicsClientId=self.client)
        return max(abs(s[0][1]), abs(s[1][1]))

    def ee(self) -> tuple[list[float], list[float]]:
        """The end effector's pose: the grasp point between the finger pads (about 1.1 cm
        above the finger tips) and the hand's orientation (z points out of the fingers)."""
        s = p.getLinkState(self.body, EE, computeForwardKinematics=True, physicsClientId=self.client)
        return list(s[4]), list(s[5])

    def link_aabb(self, link: int):
        """The axis-aligned box ([x, y, z] low, high) of one link."""
        return p.getAABB(self.body, link, physicsClientId=self.client)

    def pointing_down(self, tolerance: float = 0.15) -> bool:
        """Whether the fingers point down, within ``tolerance`` rad."""
        _, orn = self.ee()
        z = geom.rotate(orn, (0.0, 0.0, 1.0))
        return z[2] < -math.cos(tolerance)

    # -- commands ---------------------------------------------------------
    def command(self, q):
        """Send joint position targets (clamped to the limits)."""
        q = [min(UPPER[i], max(LOWER[i], v)) for i, v in enumerate(q)]
        self.target = q
        p.setJointMotorControlArray(
            self.body, ARM, p.POSITION_CONTROL, targetPositions=q, forces=FORCES,
            positionGains=[POSITION_GAIN] * 7, velocityGains=[1.0] * 7, physicsClientId=self.client,
        )

    def hold(self):
        """Stop where the arm is now."""
        self.command(self.q())

    def grip(self, width: float):
        """Finger target per finger (0 closed .. 0.04 open) at the configured force."""
        self.finger_target = width
        p.setJointMotorControlArray(
            self.body, FINGERS, p.POSITION_CONTROL, targetPositions=[width, width],
            forces=[self.grip_force, self.grip_force], physicsClientId=self.client,
        )

    # -- kinematics -------------------------------------------------------
    def _ik_fk(self, q) -> tuple[list[float], list[float]]:
        p.resetJointStatesMultiDof(self.ik_body, ARM, [[v] for v in q], physicsClientId=self.ik_client)
        s = p.getLinkState(self.ik_body, EE, computeForwardKinematics=True, physicsClientId=self.ik_client)
        return list(s[4]), list(s[5])

    def fk(self, q) -> tuple[list[float], list[float]]:
        """End-effector pose for joint values q (on the IK twin)."""
        return self._ik_fk(q)

    def ik(self, pos, orn, seed=None, q7_rest=None) -> tuple[list[float], float]:
        """Joint values reaching (pos, orn) and the remaining position error in metres.

        Null-space IK keeps the arm near a comfortable posture; Newton steps from
        that answer (``_newton``) remove its millimetre bias. Where the answer is
        farther off (large turns), plain IK passes seeded from it come first.
        """
        seed = list(seed if seed is not None else self.target)
        q7 = seed[6] if q7_rest is None else q7_rest
        c, b = self.ik_client, self.ik_body
        self._ik_fk(seed)
        lower, upper = LOWER + [0.0, 0.0], UPPER + [0.04, 0.04]
        sol = p.calculateInverseKinematics(
            b, EE, pos, orn, lowerLimits=lower, upperLimits=upper,
            jointRanges=[u - lo for u, lo in zip(upper, lower)], restPoses=_ik_rest(q7) + [0.04, 0.04],
            maxNumIterations=100, residualThreshold=1e-5, physicsClientId=c,
        )
        q = [min(UPPER[i], max(LOWER[i], v)) for i, v in enumerate(sol[:7])]
        for _ in range(3):  # far off (a large turn): plain IK passes seeded from the answer first
            cur, cur_orn = self._ik_fk(q)
            if geom.norm(geom.sub(pos, cur)) < NEWTON_NEAR and geom.angle_between(cur_orn, orn) < NEWTON_NEAR_ANGLE:
                break
            sol = p.calculateInverseKinematics(
                b, EE, pos, orn, maxNumIterations=50, residualThreshold=1e-6, physicsClientId=c
            )
            q = [min(UPPER[i], max(LOWER[i], v)) for i, v in enumerate(sol[:7])]
        q = self._newton(q, pos, orn, NEWTON_REFINE, one_step_near=False)
        return q, self._error(q, pos, orn)

    def ik_local(self, pos, orn, seed) -> tuple[list[float], float]:
        """IK seeded from ``seed`` without the null-space pull: for small, continuous steps.

        A motion's next target is a few millimetres from the last solution, where one
        Newton step lands within about 0.1 mm (the error is quadratic in the step);
        farther targets get more steps.
        """
        return self._newton(list(seed), pos, orn, NEWTON_LOCAL), None

    def _newton(self, q, pos, orn, iterations, one_step_near=True):
        """Damped Newton steps on the IK twin towards (pos, orn); joint limits clamp each step.

        Stops once the pose error is negligible, or (``one_step_near``) after the step
        taken from within NEWTON_NEAR of the target, which lands within about 0.2 mm.
        """
        c, b = self.ik_client, self.ik_body
        for _ in range(iterations):
            cur, cur_orn = self._ik_fk(q)
            e_pos = [pos[0] - cur[0], pos[1] - cur[1], pos[2] - cur[2]]
            e_rot = geom.rotation_vector(geom.qmul(orn, geom.qconj(cur_orn)))
            dist, angle = geom.norm(e_pos), geom.norm(e_rot)
            if dist < 1e-7 and angle < 1e-6:  # at the target already
                break
            lin, ang = p.calculateJacobian(b, EE, [0.0, 0.0, 0.0], q + [0.0, 0.0], _ZEROS, _ZEROS,
                                           physicsClientId=c)
            jac = np.array(lin + ang)[:, :7]
            dq = jac.T @ np.linalg.solve(jac @ jac.T + NEWTON_DAMPING * _EYE6, np.array(e_pos + e_rot))
            k = min(1.0, NEWTON_MAX_STEP / max(float(np.abs(dq).max()), 1e-12))  # far away: smaller steps
            q = [min(UPPER[i], max(LOWER[i], q[i] + k * float(dq[i]))) for i in range(7)]
            if one_step_near and dist < NEWTON_NEAR and angle < NEWTON_NEAR_ANGLE:
                break
        return q

    def _error(self, q, pos, orn) -> float:
        reached, reached_orn = self._ik_fk(q)
        err = geom.norm(geom.sub(reached, pos))
        if geom.angle_between(reached_orn, orn) > 0.05:
            err = max(err, 1.0)  # orientation not reached: treat as unreachable
        return err
