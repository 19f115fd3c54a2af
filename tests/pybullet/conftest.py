"""The pybullet plugin's tests: one World per test module (treekit sets up the import paths)."""

import pytest

import treekit  # noqa: F401  (puts the repository and the plugin on sys.path)


@pytest.fixture(scope="module")
def world():
    from btuf_pybullet.world import World

    w = World(gui=False)
    yield w
    w.close()
