"""`btuf init-plugin`: a new plugin made from the shipped examples, renamed consistently, that
btuf finds and whose own test passes (here from its folder; tests/test_sharing_venv.py
installs it with pip in a fresh environment)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from btuf_cli.sharing import scaffold
from btuf_testing import run_btuf

PLUGINS = Path(__file__).resolve().parents[1] / "plugins"


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _files(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_text() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("simulator, example, package", [
    ("null", "btuf-example", "btuf_example"), ("pybullet", "btuf-example-pybullet", "btuf_example_pybullet")])
def test_the_new_plugin_is_the_example_renamed(here, simulator, example, package):
    code, out, err = run_btuf("init-plugin", "door_bell", "--simulator", simulator)
    assert (code, out) == (0, "btuf-door-bell\n"), err
    made = _files(here / "btuf-door-bell")
    source = {name: text for name, text in _files(PLUGINS / example).items()
              if "__pycache__" not in name and ".egg-info" not in name}
    assert sorted(made) == sorted(name.replace(package, "btuf_door_bell") for name in source)
    for name, text in made.items():
        text = text.replace(f"example plugin {example}:", "")  # the README's note says where it came from
        assert "btuf_example" not in text and "btuf-example" not in text and "](../" not in text, name
    pyproject = made["pyproject.toml"]
    assert 'name = "btuf-door-bell"' in pyproject and '\ndoor_bell = "btuf_door_bell"\n' in pyproject
    assert 'packages = ["btuf_door_bell"]' in pyproject
    assert 'PLUGIN = "door_bell"' in made["tests/test_plugin.py"]
    assert made["README.md"].startswith("# btuf-door-bell\n\n*Made by `btuf init-plugin door_bell")
    # everything but the names is the example's: the two cannot drift apart
    init = "btuf_door_bell/__init__.py"
    assert made[init] == scaffold.renamed(source[f"{package}/__init__.py"], scaffold.TEMPLATES[simulator], "door_bell")


@pytest.mark.slow  # its own test starts btuf seven times
def test_the_new_plugin_is_found_and_its_own_test_passes(here):
    assert run_btuf("init-plugin", "door", "-o", "plug")[0] == 0
    site = here / "site"
    info = site / "btuf_door-0.1.0.dist-info"  # what `pip install -e plug` would leave
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: btuf-door\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text("[btuf]\ndoor = btuf_door\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(here / "plug"), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "plug/tests"],
                          cwd=here, env=env, capture_output=True, text=True)
    assert proc.returncode == 0 and "2 passed" in proc.stdout, proc.stdout + proc.stderr


@pytest.mark.parametrize("args, says", [
    (["init-plugin", "Door"], "'Door' is no plugin name"),
    (["init-plugin", "btuf-door"], "is no plugin name"),
    (["init-plugin", "learned"], "shipped with btuf already"),
    (["init-plugin", "pybullet"], "shipped with btuf already"),
    (["init-plugin", "door", "--simulator", "gazebo"], "starts from the example for null or pybullet"),
    (["init-plugin", "door", "-o", "full"], "full: is not empty"),
    (["init-plugin", "door", "-o", "file.txt"], "exists and is not a folder"),
    (["init-plugin", "door", "-o", "nowhere/door"], "nowhere: no such folder"),
])
def test_bad_input_is_one_line_and_writes_nothing(here, args, says):
    (here / "full").mkdir()
    (here / "full" / "mine.txt").write_text("mine")
    (here / "file.txt").write_text("mine")
    before = sorted(p.name for p in here.rglob("*"))
    code, out, err = run_btuf(*args)
    assert code == 2 and out == "" and err.startswith("btuf: error: ") and err.count("\n") == 1 and says in err, err
    assert sorted(p.name for p in here.rglob("*")) == before
