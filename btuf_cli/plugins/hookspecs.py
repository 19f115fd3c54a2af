"""btuf's hook specifications. Each hook receives a ``register`` callback.

Built-in plugins register exactly as third-party ones do; btuf calls every
implementation separately, so one plugin's exception never hides another's work.
"""

import pluggy

hookspec = pluggy.HookspecMarker("btuf")


@hookspec
def btuf_register_skills(register):
    """Register actions: call ``register(Skill(...))`` once per skill."""


@hookspec
def btuf_register_conditions(register):
    """Register conditions: call ``register(Condition(...))`` once per condition."""


@hookspec
def btuf_register_simulators(register):
    """Register simulators: call ``register(Simulator(...))``. A simulator must come
    with a skill named ``Idler`` for it (the guided structure's I0 and I1)."""


@hookspec
def btuf_register_scenes(register):
    """Register scene files by name: call ``register(Scene(...))``."""
