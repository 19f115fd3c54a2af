"""The parsed-tree cache: large trees skip TOML parsing, and a changed file is never served stale."""

from __future__ import annotations

import tomllib

import pytest

from btuf_cli.document import cache, edits, store
from btuf_cli.errors import BtufError


def big_tree(n=900):
    tree = edits.new_guided("big")
    for i in range(n):
        tree, _ = edits.add_leaf(tree, "action", "Wait", {"ticks": i})
    return tree


def test_large_tree_is_parsed_once(monkeypatch):
    text = store.dumps(big_tree())
    assert len(text) >= cache.PARSED_MIN_BYTES
    first = store.loads(text)
    monkeypatch.setattr(tomllib, "loads", lambda *_: pytest.fail("parsed again"))
    assert store.dumps(store.loads(text)) == store.dumps(first) == text


def test_changed_text_is_parsed_afresh():
    text = store.dumps(big_tree())
    store.loads(text)
    changed = text.replace("ticks = 5\n", "ticks = 6\n", 1)
    tree = store.loads(changed)
    assert store.dumps(tree) == changed


def test_small_trees_are_not_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("BTUF_CACHE_DIR", str(tmp_path / "c"))
    store.loads(store.dumps(edits.new_guided("small")))
    assert not (tmp_path / "c").exists()


def test_an_entry_for_another_text_with_the_same_name_is_not_served(monkeypatch):
    text = store.dumps(big_tree())
    other = text.replace("ticks = 5\n", "ticks = 6\n", 1)
    store.loads(other)
    # as if both texts had the same length and CRC-32: the entry's name says nothing
    monkeypatch.setattr(cache, "_parsed_path", lambda _text: next((cache.folder() / "trees").glob("*.json")))
    assert cache.parsed_tree(other) is not None
    assert cache.parsed_tree(text) is None
    assert store.dumps(store.loads(text)) == text


def test_cached_document_is_still_validated():
    text = store.dumps(big_tree())
    broken = text.replace('root = "R0"', 'root = "nope"')
    store.loads(text)
    with pytest.raises(BtufError, match="root 'nope' is not a node"):
        store.loads(broken)
    with pytest.raises(BtufError, match="root 'nope' is not a node"):
        store.loads(broken)  # from the cache now


def test_unwritable_cache_only_costs_speed(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("BTUF_CACHE_DIR", str(blocker))
    text = store.dumps(big_tree())
    assert store.dumps(store.loads(text)) == text


def test_a_value_json_cannot_hold_is_a_clean_error():
    text = store.dumps(big_tree()).replace("ticks = 3\n", "ticks = 1979-05-27\n", 1)
    with pytest.raises(BtufError, match="params values must be numbers"):
        store.loads(text)


def test_old_entries_are_dropped(monkeypatch):
    monkeypatch.setattr(cache, "PARSED_KEEP", 3)
    base = store.dumps(big_tree())
    for i in range(6):
        store.loads(base + f"# {i}\n")
    assert len(list((cache.folder() / "trees").glob("*.json"))) == 3


@pytest.mark.parametrize("entry", ["[" * 100000 + "]" * 100000, "[]", '{"text": TEXT, "doc": [1]}',
                                   '{"text": TEXT, "doc": "format nodes"}'])
def test_a_damaged_entry_only_costs_speed(entry):
    import json

    text = store.dumps(big_tree())
    store.loads(text)
    cache._parsed_path(text).write_text(entry.replace("TEXT", json.dumps(text)))
    assert store.dumps(store.loads(text)) == text


def test_a_damaged_registry_cache_is_made_again():
    from btuf_cli.plugins import registry

    registry.registry_cached(True)
    path = registry._cache_path(True)
    for damage in ("[" * 100000 + "]" * 100000, "[1]", '"x"', '{"format": [], "for": {}}'):
        path.write_text(damage)
        assert "Wait" in registry.registry_cached(True).entries["skills"], damage
