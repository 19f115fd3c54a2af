"""The example's py_trees behaviours (imported only when `btuf run` builds a tree).

btuf calls each factory as ``factory(sim, **params)``: ``sim`` is the simulator
instance (here the built-in ``null`` world, whose ``facts`` dict is its whole
state) and ``params`` are the node's parameters, already type-checked.
"""

import py_trees
from py_trees.common import Status

from btuf_cli.api import BtufError

FACT = "Knocked"


class Knock(py_trees.behaviour.Behaviour):
    """An action: RUNNING for each knock, then SUCCESS with the fact recorded."""

    def __init__(self, sim, times: int = 2):
        super().__init__("Knock")
        if times < 1:
            raise BtufError(f"Knock: times must be at least 1, not {times}")
        self.sim, self.times, self.knocks = sim, times, 0

    def initialise(self):  # called each time the action starts afresh
        self.knocks = 0

    def update(self):
        if self.knocks < self.times:
            self.knocks += 1
            self.feedback_message = f"knock {self.knocks}/{self.times}"
            return Status.RUNNING
        self.sim.facts[FACT] = True
        self.feedback_message = "knocked"
        return Status.SUCCESS


class Knocked(py_trees.behaviour.Behaviour):
    """A condition: SUCCESS or FAILURE in one tick, never RUNNING."""

    def __init__(self, sim):
        super().__init__("Knocked")
        self.sim = sim

    def update(self):
        return Status.SUCCESS if self.sim.facts.get(FACT) else Status.FAILURE
