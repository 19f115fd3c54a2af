"""A learned skill's movement primitive: a Cartesian DMP of movement_primitives.

The primitive's state is (x, y, z, qw, qx, qy, qz) in the skill's frame (movement_primitives
writes quaternions w first; btuf's files and PyBullet write them x, y, z, w only outside
this module). Imports numpy and movement_primitives: only teaching and runs load it.
"""

from __future__ import annotations

import numpy as np
from movement_primitives.dmp import CartesianDMP


def wxyz(q) -> list:
    return [q[3], q[0], q[1], q[2]]


def xyzw(q) -> list:
    return [q[1], q[2], q[3], q[0]]


def build(mp: dict, dt: float, speed: float = 1.0) -> CartesianDMP:
    """The DMP a learned-skill file's ``primitive`` table describes, stepping ``dt`` seconds."""
    dmp = CartesianDMP(execution_time=mp["execution_time"] / speed, dt=dt,
                       n_weights_per_dim=mp["n_weights_per_dim"], alpha_y=mp["alpha_y"], beta_y=mp["beta_y"])
    dmp.set_weights(np.asarray(mp["weights"], dtype=float))
    dmp.configure(start_y=np.asarray(mp["start"], dtype=float), goal_y=np.asarray(mp["goal"], dtype=float))
    return dmp


class Stepper:
    """One step of a primitive per call, from a start to a goal in its frame (state as above)."""

    def __init__(self, mp: dict, dt: float, start, goal=None, speed: float = 1.0):
        self.dmp = build(mp, dt, speed)
        goal = np.asarray(mp["goal"] if goal is None else goal, dtype=float)
        start = np.asarray(start, dtype=float)
        if float(np.dot(start[3:], goal[3:])) < 0:  # the same orientation, the short way round
            start[3:] = -start[3:]
        self.dmp.configure(start_y=start, goal_y=goal)
        self.dmp.reset()
        self.y = start.copy()
        self.yd = np.zeros(6)
        self.duration = self.dmp.execution_time_
        self.goal = goal

    def step(self) -> list:
        self.y, self.yd = self.dmp.step(self.y, self.yd)
        return [float(v) for v in self.y]

    def rollout(self, extra: float = 0.0) -> list:
        """The whole motion at once (plots and tests): states until the execution time (+ extra)."""
        out = [[float(v) for v in self.y]]
        steps = int(round((self.duration + extra) / self.dmp.dt_))
        for _ in range(steps):
            out.append(self.step())
        return out
