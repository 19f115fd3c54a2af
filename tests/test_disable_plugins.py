"""Switching one plugin off, as pytest's `-p no:NAME`: `--disable-plugin NAME` (repeatable)
and BTUF_DISABLE_PLUGINS=a,b; never imported, listed as disabled, part of the cache's key."""

from __future__ import annotations

import json

import pytest

from btuf_testing import make_dist, run_btuf

KNOCKER = '''
    from btuf_cli.api import Skill, hookimpl

    @hookimpl
    def btuf_register_skills(register):
        register(Skill("Knock", "Knock.", "btuf_knocker:nothing", simulators=("null",)))
'''


@pytest.fixture
def site(tmp_path, monkeypatch):
    folder = tmp_path / "site"
    folder.mkdir()
    make_dist(folder, "btuf_knocker", KNOCKER, "knocker")
    make_dist(folder, "btuf_bomb", "raise RuntimeError('imported')\n", "bomb")
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.chdir(tmp_path)
    return folder


def plugins(*options) -> dict:
    code, out, err = run_btuf(*options, "plugins", "--json")
    return code, {p["name"]: p for p in json.loads(out)}


def test_a_disabled_plugin_is_never_imported_and_listed_as_disabled(site, monkeypatch):
    code, found = plugins()
    assert code == 1 and "imported" in found["bomb"]["error"]  # broken while it is loaded
    code, found = plugins("--disable-plugin", "bomb")
    assert code == 0 and found["bomb"]["disabled"] and found["bomb"]["error"] is None
    assert not found["knocker"]["disabled"] and found["knocker"]["provides"] == {"skills": ["Knock"]}
    monkeypatch.setenv("BTUF_DISABLE_PLUGINS", "bomb, knocker")
    code, found = plugins()
    assert code == 0 and found["bomb"]["disabled"] and found["knocker"]["disabled"]
    assert found["knocker"]["provides"] == {}
    code, out, _ = run_btuf("plugins")
    assert code == 0 and "disabled" in out


def test_the_option_lasts_one_command_and_is_part_of_the_cache_key(site):
    assert run_btuf("--disable-plugin", "bomb", "new", "t.toml")[0] == 0
    code, out, err = run_btuf("--disable-plugin", "bomb", "add-action", "t.toml", "Knock")
    assert (code, out) == (0, "a1\n"), err
    before = (site.parent / "t.toml").read_bytes()
    code, _, err = run_btuf("--disable-plugin", "bomb", "--disable-plugin", "knocker", "add-action", "t.toml", "Knock")
    assert code == 2 and err.startswith("btuf: error: unknown skill 'Knock'") and err.count("\n") == 1
    assert (site.parent / "t.toml").read_bytes() == before
    code, _, err = run_btuf("--disable-plugin", "bomb,knocker", "run", "t.toml", "--simulator", "null")
    assert code == 2 and "plugin 'knocker' is switched off" in err and "a1 Knock needs it" in err, err
    code, out, err = run_btuf("--disable-plugin", "bomb", "add-action", "t.toml", "Knock")
    assert (code, out) == (0, "a2\n"), err
