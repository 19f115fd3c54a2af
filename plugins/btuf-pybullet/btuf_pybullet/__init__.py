"""btuf-pybullet: btuf's default simulator, the thesis's pick-and-place world in PyBullet.

Importing this package (or its ``plugin`` module) stays cheap; physics loads only
when btuf calls the simulator factory ``btuf_pybullet.world:World``.
"""

__version__ = "0.1.0"
