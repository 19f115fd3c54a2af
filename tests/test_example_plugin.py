"""The example plugin end to end, as a user would meet it: build its wheel, install it
into a fresh virtual environment next to btuf, use it, uninstall it.

Nothing is mocked: discovery goes through the real entry-point group ``btuf`` of the
new environment, and every command runs that environment's own ``btuf`` script
(``venvkit`` builds the environment).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from venvkit import PLUGINS, btuf_source, build_wheel, check as _check, fresh_env

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """A fresh virtual environment with btuf installed (not editable) and no plugins."""
    pytest.importorskip("build")
    base = tmp_path_factory.mktemp("example-plugin")
    btuf_wheel = build_wheel(btuf_source(base / "src"), base / "wheels-btuf")
    example_wheel = build_wheel(PLUGINS / "btuf-example", base / "wheels-example")
    return {**fresh_env(base, [btuf_wheel]), "wheel": example_wheel}


def _names(items) -> set[str]:
    return {item["name"] for item in items}


def _refused(proc, name: str) -> None:
    assert proc.returncode == 2, f"expected exit 2, got {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    assert repr(name) in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr


def test_example_plugin_install_use_uninstall(env):
    run, python, btuf, work = env["run"], env["python"], env["btuf"], env["work"]
    tree, other = work / "t.toml", work / "u.toml"

    # The environment's btuf is its own copy, and it sees no plugin but the built-in one.
    where = _check(run(python, "-c", "import btuf_cli; print(btuf_cli.__file__)"), "import btuf_cli").stdout
    assert Path(where.strip()).resolve().is_relative_to(env["site"].resolve()), where
    plugins = json.loads(_check(run(btuf, "plugins", "--json"), "btuf plugins").stdout)
    assert [p["name"] for p in plugins] == ["builtin", "learned"] and all(p["builtin"] for p in plugins), plugins
    _check(run(btuf, "new", other), "btuf new")
    _refused(run(btuf, "add-action", other, "Knock"), "Knock")  # fills the edit cache without it
    has_run = run(btuf, "run", "--help").returncode == 0

    _check(run(python, "-m", "pip", "install", "--no-deps", "--no-index", env["wheel"]), "pip install btuf-example")

    # Registering is light: importing the plugin module does not import py_trees.
    _check(run(python, "-c", "import sys, btuf_example; assert 'py_trees' not in sys.modules, 'py_trees imported'"),
           "light registration")

    # Discovered ...
    plugins = {p["name"]: p for p in json.loads(_check(run(btuf, "plugins", "--json"), "btuf plugins").stdout)}
    example = plugins.get("example")
    assert example is not None, plugins
    assert example["distribution"] == "btuf-example" and example["version"] == "0.1.0", example
    assert example["error"] is None and example["builtin"] is False, example
    assert example["provides"] == {"skills": ["Knock"], "conditions": ["Knocked"]}, example

    # ... listed with its parameters ...
    skills = json.loads(_check(run(btuf, "skills", "--json"), "btuf skills").stdout)
    knock = [s for s in skills["actions"] if s["name"] == "Knock"]
    assert len(knock) == 1, skills["actions"]
    assert knock[0]["plugin"] == "example" and knock[0]["simulators"] == ["null"], knock
    assert knock[0]["params"] == [
        {"name": "times", "type": "int", "default": 2, "help": "how many knocks (one tick each)"}
    ], knock
    assert knock[0]["achieves"] == ["Knocked"], knock
    assert "Knocked" in _names(skills["conditions"]), skills["conditions"]
    assert {"Wait", "Idler"} <= _names(skills["actions"])  # built-ins stay

    # ... and usable in a tree (the edit cache notices the new distribution).
    _check(run(btuf, "new", tree), "btuf new")
    cond_id = _check(run(btuf, "add-condition", tree, "Knocked"), "add-condition Knocked").stdout.split()
    act_id = _check(run(btuf, "add-action", tree, "Knock", "--param", "times=3"), "add-action Knock").stdout.split()
    assert len(cond_id) == 1 and len(act_id) == 1
    text = tree.read_text(encoding="utf-8")
    assert 'name = "Knock"' in text and "times = 3" in text and 'name = "Knocked"' in text, text
    shown = _check(run(btuf, "show", tree), "btuf show").stdout
    assert "Knock" in shown and "Knocked?" in shown, shown

    # A parameter of the wrong type is refused, and the tree is left alone.
    bad = run(btuf, "add-action", tree, "Knock", "--param", "times=abc")
    assert bad.returncode == 2 and "times" in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
    bad = run(btuf, "add-action", tree, "Knock", "--param", "loudly=true")
    assert bad.returncode == 2 and "loudly" in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
    assert tree.read_text(encoding="utf-8") == text

    if has_run:  # `btuf run` exists: the tree succeeds in the null world
        done = _check(run(btuf, "run", tree, "--simulator", "null", "--json"), "btuf run")
        assert "success" in done.stdout.lower(), done.stdout

    # --no-plugins and BTUF_NO_PLUGINS=1 hide it; built-ins stay (list and edit paths).
    for flags, extra in ((["--no-plugins"], None), ([], {"BTUF_NO_PLUGINS": "1"})):
        skills = json.loads(_check(run(btuf, *flags, "skills", "--json", extra_env=extra), "skills").stdout)
        assert "Knock" not in _names(skills["actions"]) and "Knocked" not in _names(skills["conditions"])
        assert {"Wait", "Idler", "SetFact"} <= _names(skills["actions"]), skills
        plugins = json.loads(_check(run(btuf, *flags, "plugins", "--json", extra_env=extra), "plugins").stdout)
        assert [p["name"] for p in plugins] == ["builtin", "learned"] and all(p["builtin"] for p in plugins), plugins
        _refused(run(btuf, *flags, "add-action", other, "Knock", extra_env=extra), "Knock")
        _check(run(btuf, *flags, "add-action", other, "Wait", extra_env=extra), "add-action Wait")

    _check(run(python, "-m", "pip", "uninstall", "-y", "btuf-example"), "pip uninstall")

    # Gone again: unknown everywhere, with one clear line and exit 2.
    plugins = json.loads(_check(run(btuf, "plugins", "--json"), "btuf plugins").stdout)
    assert [p["name"] for p in plugins] == ["builtin", "learned"] and all(p["builtin"] for p in plugins), plugins
    skills = json.loads(_check(run(btuf, "skills", "--json"), "btuf skills").stdout)
    assert "Knock" not in _names(skills["actions"])
    _refused(run(btuf, "add-action", other, "Knock"), "Knock")
    _refused(run(btuf, "add-condition", other, "Knocked"), "Knocked")
    _check(run(btuf, "show", tree), "btuf show of a tree naming an unknown skill")
    if has_run:  # the tree still names Knock (and Knocked): run refuses it by name
        gone = run(btuf, "run", tree, "--simulator", "null")
        assert gone.returncode == 2, f"expected exit 2, got {gone.returncode}:\n{gone.stdout}\n{gone.stderr}"
        assert "plugin 'example' is not installed (the tree's leaf" in gone.stderr, gone.stderr
        assert " Knock needs it" in gone.stderr or " Knocked? needs it" in gone.stderr, gone.stderr
        assert "Traceback" not in gone.stderr, gone.stderr


def test_export_and_import_in_a_regular_install(env):
    """The interchange subpackage ships in the wheel: a tree goes to BT.CPP XML and back."""
    run, btuf, work = env["run"], env["btuf"], env["work"]
    _check(run(btuf, "new", work / "x.toml"), "btuf new")
    _check(run(btuf, "export", work / "x.toml", "-o", work / "x.xml"), "btuf export")
    _check(run(btuf, "import", work / "x.xml", "-o", work / "y.toml", "--name", "x"), "btuf import")
    assert (work / "y.toml").read_text() == (work / "x.toml").read_text()
