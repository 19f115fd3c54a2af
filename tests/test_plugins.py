"""The plugin registry: in-process plugins through pluggy, broken plugins, duplicates, the cache."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import types

import pytest

from btuf_cli.api import Condition, Param, Simulator, Skill, hookimpl
from btuf_cli.errors import BtufError
from btuf_cli.plugins.registry import load_registry, registry_cached
from btuf_testing import btuf_executable, make_dist


def plugin(name, **hooks):
    module = types.ModuleType(name)
    for hook, fn in hooks.items():
        setattr(module, hook, hookimpl(fn))
    return module


def skills(*records):
    def btuf_register_skills(register):
        for record in records:
            register(record)

    return btuf_register_skills


WAVE = Skill("Wave", "Wave.", "x:y", params=(Param("times", int, 2, "how often"),), simulators=("sim",))


def test_in_process_plugin_registers_through_pluggy():
    reg = load_registry(no_plugins=True, extra=[("mine", plugin("mine", btuf_register_skills=skills(WAVE)))])
    entry = reg.find("skills", "Wave")
    assert entry.plugin == "mine" and entry.params[0]["type"] == "int" and entry.simulators == ["sim"]
    assert reg.check_params(entry, {"times": 3}) == {"times": 3}
    with pytest.raises(BtufError, match="no parameter 'speed'"):
        reg.check_params(entry, {"speed": 1})
    with pytest.raises(BtufError, match="must be an integer"):
        reg.check_params(entry, {"times": "x"})
    info = [p for p in reg.plugins if p.name == "mine"][0]
    assert info.provides == {"skills": ["Wave"]}


def test_builtins_always_present():
    reg = load_registry(no_plugins=True)
    assert {"Idler", "Wait", "SetFact"} <= set(reg.names("skills"))
    assert "null" in reg.names("simulators")
    assert reg.plugins[0].builtin


def test_unknown_names_suggest_close_ones():
    reg = load_registry(no_plugins=True)
    with pytest.raises(BtufError, match="did you mean Wait"):
        reg.find("skills", "wait")
    with pytest.raises(BtufError, match="is a condition"):
        reg.find("skills", "FactHolds")


def test_duplicate_names_name_both_and_prefix_picks_one():
    a = plugin("alpha", btuf_register_skills=skills(WAVE))
    b = plugin("beta", btuf_register_skills=skills(WAVE))
    reg = load_registry(no_plugins=True, extra=[("alpha", a), ("beta", b)])
    with pytest.raises(BtufError, match="registered by both alpha and beta; write alpha:Wave or beta:Wave"):
        reg.find("skills", "Wave")
    assert reg.find("skills", "Wave", plugin="beta").plugin == "beta"


def test_same_name_for_different_simulators_is_no_clash():
    other = Skill("Wave", "Wave elsewhere.", "x:z", simulators=("other",))
    reg = load_registry(no_plugins=True, extra=[("a", plugin("a", btuf_register_skills=skills(WAVE))), ("b", plugin("b", btuf_register_skills=skills(other)))])
    assert reg.find("skills", "Wave", simulator="other").plugin == "b"
    assert reg.find("skills", "Wave", simulator="sim").plugin == "a"


def test_raising_hook_is_recorded_and_others_keep_working():
    def boom(register):
        register(WAVE)
        raise RuntimeError("kaboom")

    reg = load_registry(no_plugins=True, extra=[("bad", plugin("bad", btuf_register_skills=boom))])
    bad = [p for p in reg.plugins if p.name == "bad"][0]
    assert "kaboom" in bad.error
    assert "Wave" not in reg.names("skills")  # half-registered work is dropped
    assert "Wait" in reg.names("skills")


def test_wrong_record_type_is_a_plugin_error():
    reg = load_registry(no_plugins=True, extra=[("odd", plugin("odd", btuf_register_skills=skills("not a skill")))])
    assert "takes a btuf_cli.api.Skill" in [p for p in reg.plugins if p.name == "odd"][0].error


def test_simulator_without_idler_is_incomplete():
    def sims(register):
        register(Simulator("lonely", "No idler.", "x:y"))

    reg = load_registry(no_plugins=True, extra=[("s", plugin("s", btuf_register_simulators=sims))])
    assert reg.incomplete_simulators() == ["lonely"]


# --- real entry points: fake installed distributions on PYTHONPATH ----------


GOOD = """
from btuf_cli.api import Condition, Skill, hookimpl

@hookimpl
def btuf_register_skills(register):
    register(Skill("Wave", "Wave the hand.", "good_plugin:nothing", simulators=("null",)))

@hookimpl
def btuf_register_conditions(register):
    register(Condition("Waved", "Whether we waved.", "good_plugin:nothing", simulators=("null",)))
"""


@pytest.fixture
def site(tmp_path):
    folder = tmp_path / "site"
    folder.mkdir()
    return folder


def run(site, *args, env=None):
    full = dict(os.environ, PYTHONPATH=str(site), **(env or {}))
    return subprocess.run([btuf_executable(), *map(str, args)], capture_output=True, text=True, env=full, cwd=site.parent)


def test_entry_point_plugin_is_discovered_listed_and_usable(site):
    make_dist(site, "good_plugin", GOOD)
    plugins = json.loads(run(site, "plugins", "--json").stdout)
    good = [p for p in plugins if p["name"] == "good_plugin"][0]
    assert good["version"] == "0.3" and good["provides"] == {"skills": ["Wave"], "conditions": ["Waved"]}
    listed = json.loads(run(site, "skills", "--json").stdout)
    assert "Wave" in [s["name"] for s in listed["actions"]]
    assert run(site, "new", "t.toml").returncode == 0
    assert run(site, "add-action", "t.toml", "Wave").stdout == "a1\n"
    assert run(site, "add-condition", "t.toml", "good_plugin:Waved?").stdout == "c1\n"
    # --no-plugins and BTUF_NO_PLUGINS hide it; built-ins stay.
    for args, env in ((("--no-plugins", "add-action", "t.toml", "Wave"), None), (("add-action", "t.toml", "Wave"), {"BTUF_NO_PLUGINS": "1"})):
        proc = run(site, *args, env=env)
        assert proc.returncode == 2 and "unknown skill 'Wave'" in proc.stderr
    assert run(site, "--no-plugins", "add-action", "t.toml", "Wait").returncode == 0


def test_cache_notices_a_plugin_removed_and_added(site):
    make_dist(site, "good_plugin", GOOD)
    assert run(site, "new", "t.toml").returncode == 0
    assert run(site, "add-action", "t.toml", "Wave").returncode == 0
    for path in sorted(site.glob("good_plugin*"), reverse=True):
        if path.is_dir():
            for inner in path.iterdir():
                inner.unlink()
            path.rmdir()
        else:
            path.unlink()
    proc = run(site, "add-action", "t.toml", "Wave")
    assert proc.returncode == 2 and "unknown skill 'Wave'" in proc.stderr


@pytest.mark.parametrize(
    "source, needle",
    [
        ("raise ImportError('missing dependency frobnicate')\n", "frobnicate"),
        ("from btuf_cli.api import hookimpl\n@hookimpl\ndef btuf_register_skills(register):\n    raise ValueError('hook exploded')\n", "hook exploded"),
    ],
)
def test_broken_plugin_is_shown_and_every_command_keeps_working(site, source, needle):
    make_dist(site, "broken_plugin", source)
    make_dist(site, "good_plugin", GOOD)
    plugins = run(site, "plugins", "--json")
    assert plugins.returncode == 1  # so that CI notices a broken plugin
    broken = [p for p in json.loads(plugins.stdout) if p["name"] == "broken_plugin"][0]
    assert needle in broken["error"]
    table = run(site, "plugins")
    assert table.returncode == 1 and "broken" in table.stdout
    skills = run(site, "skills")
    assert skills.returncode == 0 and "Wave" in skills.stdout
    assert skills.stderr.count("broken_plugin") == 1  # warns once, naming it
    assert run(site, "new", "t.toml").returncode == 0
    edit = run(site, "add-action", "t.toml", "Wave")
    assert edit.returncode == 0 and edit.stdout == "a1\n"
    assert "broken_plugin" in edit.stderr and "Traceback" not in edit.stderr
    for args in (("show", "t.toml"), ("log", "t.toml"), ("stats", "t.toml"), ("undo", "t.toml")):
        assert run(site, *args).returncode == 0, args


def test_duplicate_across_distributions(site):
    make_dist(site, "good_plugin", GOOD)
    make_dist(site, "twin_plugin", GOOD.replace("good_plugin", "twin_plugin"))
    assert run(site, "new", "t.toml").returncode == 0
    proc = run(site, "add-action", "t.toml", "Wave")
    assert proc.returncode == 2
    assert "registered by both good_plugin and twin_plugin" in proc.stderr
    assert run(site, "add-action", "t.toml", "twin_plugin:Wave").stdout == "a1\n"


def test_completion_of_partial_names(tmp_path):
    env = dict(os.environ, _BTUF_COMPLETE="complete_bash", COMP_WORDS="btuf add-action t.toml Wa", COMP_CWORD="3")
    proc = subprocess.run([btuf_executable()], env=env, capture_output=True, text=True, cwd=tmp_path)
    assert proc.stdout.split() == ["Wait"]
    env.update(COMP_WORDS="btuf chain t.toml --condition Fact", COMP_CWORD="4")
    proc = subprocess.run([btuf_executable()], env=env, capture_output=True, text=True, cwd=tmp_path)
    assert proc.stdout.split() == ["FactHolds"]


def test_trace_hooks_switch(site):
    proc = run(site, "plugins", env={"BTUF_TRACE_HOOKS": "1"})
    assert "btuf_register_skills" in proc.stderr


def test_misspelled_hook_marks_the_plugin_broken():
    def btuf_register_skill(register):  # missing "s"
        register(WAVE)

    module = types.ModuleType("typo")
    module.btuf_register_skill = hookimpl(btuf_register_skill)
    reg = load_registry(no_plugins=True, extra=[("typo", module)])
    assert "unknown hook btuf_register_skill" in [p for p in reg.plugins if p.name == "typo"][0].error


def test_fixed_plugin_is_noticed_at_once(site):
    make_dist(site, "good_plugin", "raise ImportError('not yet')\n")
    assert run(site, "new", "t.toml").returncode == 0
    assert run(site, "add-action", "t.toml", "Wave").returncode == 2
    (site / "good_plugin.py").write_text(textwrap.dedent(GOOD))
    assert run(site, "add-action", "t.toml", "Wave").stdout == "a1\n"


def test_markup_in_plugin_errors_is_shown_verbatim(site):
    make_dist(site, "odd_plugin", "raise ImportError('needs list[int] and [/bold]')\n")
    proc = run(site, "plugins")
    assert proc.returncode == 1 and "list[int]" in proc.stdout.replace("\n", " ")


def test_loading_every_installed_plugin_imports_nothing_heavy():
    """Listing skills (the live registry, all entry points) never imports py_trees or a simulator."""
    code = (
        "import sys\nfrom btuf_cli.plugins.registry import load_registry\nreg = load_registry()\n"
        "assert reg.names('skills'), 'no skills'\n"
        "print(','.join(m for m in ('py_trees', 'pybullet', 'numpy', 'scipy', 'movement_primitives', 'graphviz')"
        " if m in sys.modules))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == ""


def test_a_command_that_ran_plugin_code_exits_normally(site):
    """One-shot commands skip the interpreter's teardown, but not once plugin code ran:
    a plugin's atexit work (flushing a log, say) still happens."""
    marker = site.parent / "atexit-ran"
    make_dist(site, "tidy_plugin", GOOD.replace("good_plugin", "tidy_plugin") + textwrap.dedent(f"""
        import atexit, pathlib
        atexit.register(lambda: pathlib.Path({str(marker)!r}).write_text("yes"))
    """))
    assert run(site, "skills", "--json").returncode == 0
    assert marker.read_text() == "yes"
