"""Two plugins, one name: a leaf keeps the plugin it was added with, a bare name prefers
the simulator's own plugin, `btuf plugins` lists the clash, suggestions qualify names."""

from __future__ import annotations

import json
import types

import pytest
from typer.testing import CliRunner

from btuf_cli.running import compile as compiler
from btuf_cli.document import edits, store
from btuf_cli.running import engine, suggest
from btuf_cli.api import Condition, Simulator, Skill, hookimpl
from btuf_cli.plugins.builtin_behaviours import FactHolds, NullWorld, SetFact, Wait
from btuf_cli.cli import app
from btuf_cli.errors import BtufError
from btuf_cli.plugins.registry import load_registry

runner = CliRunner()


def plugin(name, skills=(), conditions=(), simulators=()):
    module = types.ModuleType(name)
    for hook, records in (("btuf_register_skills", skills), ("btuf_register_conditions", conditions),
                          ("btuf_register_simulators", simulators)):
        if records:
            def register_all(register, records=records):
                for record in records:
                    register(record)

            setattr(module, hook, hookimpl(register_all))
    return module


def home_world(gui=False):
    return NullWorld(gui)


def failing(world, **_):
    return Wait(world, 0, "FAILURE")


#: "home" registers the simulator "home" and its skills; "addon" re-registers Wave for it.
HOME = plugin(
    "home",
    skills=[Skill("Wave", "Wave.", lambda w: SetFact(w, "Waved", True, 0), simulators=("home",), achieves=("Waved",)),
            Skill("Idler", "Rest.", lambda w: Wait(w, 0), simulators=("home",)),
            Skill("Walk", "Walk.", lambda w: Wait(w, 0, "FAILURE"), simulators=("home",), requires=("Waved",))],
    conditions=[Condition("Waved", "Waved?", lambda w: FactHolds(w, "Waved"), simulators=("home",))],
    simulators=[Simulator("home", "A world.", home_world)],
)
ADDON = plugin("addon", skills=[Skill("Wave", "Wave badly.", failing, simulators=("home",), achieves=("Waved",))])
OTHER = plugin("other", skills=[Skill("Wave", "Wave again.", failing, simulators=("home",))])


def registry(*extra):
    return load_registry(no_plugins=True, extra=[(m.__name__, m) for m in extra])


def test_a_bare_name_prefers_the_simulators_own_plugin():
    reg = registry(HOME, ADDON)
    assert reg.find("skills", "Wave").plugin == "home"
    assert reg.find("skills", "Wave", simulator="home").plugin == "home"
    assert reg.find("skills", "Wave", plugin="addon").plugin == "addon"
    assert reg.pin("skills", "Wave")[1] == "home"
    assert reg.pin("skills", "addon:Wave")[1] == "addon"
    assert reg.typed("skills", reg.find("skills", "Wave", "addon")) == "addon:Wave"
    assert reg.typed("skills", reg.find("skills", "Wave", "home")) == "Wave"


def test_two_add_ons_with_one_name_stay_ambiguous():
    reg = registry(ADDON, OTHER)
    with pytest.raises(BtufError, match="registered by both addon and other; write addon:Wave or other:Wave"):
        reg.pin("skills", "Wave")
    assert reg.typed("skills", reg.find("skills", "Wave", "addon")) == "addon:Wave"


def test_a_name_for_several_simulators_is_left_to_the_run():
    """Every simulator has its Idler: an edit records no plugin, the run's simulator picks."""
    reg = registry(HOME)
    entry, pinned = reg.pin("skills", "Idler")
    assert pinned is None
    assert reg.find("skills", "Idler", simulator="home").plugin == "home"
    assert reg.find("skills", "Idler", simulator="null").plugin == "builtin"
    assert reg.pin("skills", "Wait")[1] == "builtin"  # one registration: recorded


def test_conflicts_name_the_plugins_and_what_a_bare_name_means():
    reg = registry(HOME, ADDON)
    assert reg.conflicts() == [{"kind": "skills", "name": "Wave", "plugins": ["addon", "home"], "bare": "home"}]
    assert registry(ADDON, OTHER).conflicts()[0]["bare"] is None
    assert registry(HOME).conflicts() == []  # Idler for two simulators is no conflict


def run_tree(tree, reg, on_failure=None):
    world = NullWorld()
    world.reset(None, 0)
    compiled = compiler.build(compiler.plan(tree, reg, "home"), world)
    hook = on_failure and (lambda failure, _b: on_failure(compiled, world, failure))
    return compiled, engine.run(compiled, world, max_ticks=50, on_failure=hook)


def test_a_recorded_plugin_decides_what_a_run_builds():
    reg = registry(HOME, ADDON)
    goal = edits.add_leaf(edits.new_guided("t"), "condition", "Waved")[0]
    home, _ = edits.add_leaf(goal, "action", "home:Wave")
    addon, _ = edits.add_leaf(goal, "action", "addon:Wave")
    bare, _ = edits.add_leaf(goal, "action", "Wave")  # a tree written before leaves recorded plugins
    for tree, plugin_name, result in ((home, "home", "SUCCESS"), (addon, "addon", "FAILURE"), (bare, "home", "SUCCESS")):
        compiled, outcome = run_tree(tree, reg)
        assert compiled.plan.leaves["a1"].entry.plugin == plugin_name
        assert outcome.result == result
    # The recorded plugin uninstalled: refused by name, never replaced by another plugin's skill.
    with pytest.raises(BtufError, match="^plugin 'addon' is not installed \\(the tree's leaf a1 Wave needs it\\)$"):
        compiler.plan(addon, registry(HOME), "home")


def test_suggestions_qualify_a_name_that_a_bare_edit_would_not_mean():
    reg = registry(HOME, ADDON)
    tree, _ = edits.add_leaf(edits.new_guided("t"), "action", "home:Walk")

    def facts(compiled, world, failure):
        suggest.evaluate_facts(compiled, reg, "home", world, failure)

    _, result = run_tree(tree, reg, facts)
    assert result.failure.node == "a1" and result.failure.facts == {"Waved": False}
    commands = [c for c, _ in suggest.suggest(tree, "t.toml", reg, "home", result.failure)]
    assert "btuf chain t.toml --at 0 --condition Waved --action Wave" in commands
    assert "btuf chain t.toml --at 0 --condition Waved --action addon:Wave" in commands
    assert "btuf add-action t.toml addon:Wave --at 0" in commands


# --- through the command line -------------------------------------------------------


@pytest.fixture
def with_addon(monkeypatch):
    from btuf_cli.plugins import registry as plugins

    def both(no_plugins=None, extra=()):
        return load_registry(True, extra=[("home", HOME), ("addon", ADDON)])

    monkeypatch.setattr(plugins, "load_registry", both)
    monkeypatch.setattr(plugins, "registry_cached", lambda no_plugins=None: both())


def btuf(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_edits_record_the_plugin_and_plugins_lists_the_conflict(tmp_path, with_addon):
    tree = tmp_path / "t.toml"
    assert btuf("new", tree).exit_code == 0
    assert btuf("add-action", tree, "Wave").stdout == "a1\n"
    assert btuf("add-action", tree, "addon:Wave").stdout == "a2\n"
    assert btuf("add-action", tree, "Idler").stdout == "a3\n"
    nodes = store.load(tree).nodes
    assert (nodes["a1"].plugin, nodes["a2"].plugin, nodes["a3"].plugin) == ("home", "addon", None)
    assert 'plugin = "home"' in tree.read_text()
    shown = btuf("show", tree).stdout
    assert "addon:Wave" in shown and "home:Wave" in shown  # neither is a plugin btuf ships
    listing = btuf("plugins")
    assert listing.exit_code == 0
    assert "skill Wave (addon, home): a bare Wave means home:Wave; write addon:Wave or home:Wave" in " ".join(
        listing.stdout.split())
    items = {p["name"]: p for p in json.loads(btuf("plugins", "--json").stdout)}
    assert items["addon"]["conflicts"] == [{"kind": "skills", "name": "Wave", "with": ["home"], "bare": "home"}]
    assert items["builtin"]["conflicts"] == []
    skills = json.loads(btuf("skills", "--json").stdout)["actions"]
    assert {(s["plugin"], s["bare"]) for s in skills if s["name"] == "Wave"} == {("home", True), ("addon", False)}
    assert "addon:Wave" in btuf("skills").stdout


def test_an_old_tree_without_plugins_runs_as_before(tmp_path, with_addon):
    tree = tmp_path / "old.toml"
    doc = edits.new_guided("old")
    doc, _ = edits.add_leaf(doc, "condition", "Waved")
    doc, _ = edits.add_leaf(doc, "action", "Wave")
    tree.write_text(store.dumps(doc))
    before = tree.read_bytes()
    result = btuf("run", tree, "--simulator", "home", "--json")
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["result"] == "SUCCESS"
    assert tree.read_bytes() == before
