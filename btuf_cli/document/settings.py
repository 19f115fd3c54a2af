"""Settings stored in the tree file (top-level keys beside its name), as pure edits.

A setting that is off is absent from the file, so a tree that never had it keeps its
bytes, and turning it on and off again gives back the file it was.
"""

from __future__ import annotations

from dataclasses import replace

from btuf_cli.errors import BtufError
from btuf_cli.document.model import Tree

#: setting as typed → (Tree field, what it does)
SETTINGS = {
    "require-goal": ("require_goal", "`btuf run` exits 1 when the tree succeeds but its goal does not hold"),
}
_TRUE = ("true", "on", "yes", "1")
_FALSE = ("false", "off", "no", "0")


def parse_switch(setting: str, text: str) -> bool:
    word = text.strip().lower()
    if word in _TRUE:
        return True
    if word in _FALSE:
        return False
    raise BtufError(f"{setting} is on or off: give true or false, not {text!r}")


def change(tree: Tree, setting: str, text: str) -> tuple[Tree, list]:
    """``tree`` with ``setting`` set (the same object when it already was), and no new ids."""
    if setting not in SETTINGS:
        known = ", ".join(SETTINGS)
        raise BtufError(f"unknown setting {setting!r} (settings: {known})")
    name = SETTINGS[setting][0]
    value = parse_switch(setting, text)
    if bool(getattr(tree, name)) == value:
        return tree, []
    return replace(tree, **{name: True if value else None}), []


def shown(tree: Tree) -> list[str]:
    """The settings that are on, as typed (for `btuf show`)."""
    return [setting for setting, (name, _) in SETTINGS.items() if getattr(tree, name)]
