"""Text that came from a file or a command line, made safe to show on a terminal.

A tree, a world file, a learned skill or a file name is anyone's to write: an ESC in it
could retitle or clear a reader's terminal, a C1 control (``\\x9b`` starts a control
sequence too) or a bidi override could make it show something else than what is there.
Everything btuf shows goes through ``printable`` (plain text), ``markup`` (text inside
rich markup, where ``[red]`` would otherwise be a style) or ``json_text`` (JSON).
"""

from __future__ import annotations

import re

#: C0 and C1 control characters, DEL, and the marks, embeddings, overrides and isolates of
#: bidirectional text (which reorder what a terminal shows).
UNSAFE_RE = re.compile("[\x00-\x1f\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]")
#: What JSON leaves raw of those: all but C0 (which it escapes itself).
_JSON_UNSAFE_RE = re.compile("[\x7f-\x9f\u061c\u200e\u200f\u202a-\u202e\u2066-\u2069]")


def printable(text) -> str:
    """``text`` with every unsafe character shown as its escape (``\\x1b``, ``\\u202e``), and
    the bytes of a file name that are not UTF-8 as ``\\xNN``."""
    text = UNSAFE_RE.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), str(text))
    return text.encode("utf-8", "backslashreplace").decode("utf-8")


def markup(text) -> str:
    """``text`` to put inside rich markup: printable, and its brackets shown as brackets."""
    from rich.markup import escape

    return escape(printable(text))


def json_text(data, **options) -> str:
    """``data`` as JSON whose strings show no unsafe character raw (still the same JSON)."""
    import json

    return escaped_json(json.dumps(data, **options))


def escaped_json(text: str) -> str:
    """JSON text with the unsafe characters JSON leaves raw written as ``\\uXXXX``: they can
    only stand inside its strings, so the JSON means the same."""
    return _JSON_UNSAFE_RE.sub(lambda m: f"\\u{ord(m.group()):04x}", text)


def say(message: str) -> None:
    """A line for people on stderr, with whatever it quotes from files made printable."""
    import sys

    print(printable(message), file=sys.stderr)
