"""``--param key=value`` (and ``--sim-option``) parsing: values are stored typed (int, float, bool, string)."""

from __future__ import annotations

import math
import re

from btuf_cli.errors import BtufError

_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: Keys of ``btuf set``: parameters, and settings whose names have hyphens.
SETTING = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
_INT = re.compile(r"^[+-]?\d+$")
_FLOAT = re.compile(r"^[+-]?(\d+\.\d*|\.\d+|\d+)([eE][+-]?\d+)?$")


def parse_value(text: str):
    """The typed value of a string as a user writes it; quotes force a string."""
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "\"'":
        return text[1:-1]
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    if _INT.match(text):
        return int(text)
    if _FLOAT.match(text):
        return float(text)
    return text


def split(pairs: list[str] | None, what: str = "--param", keys: re.Pattern = _KEY) -> dict[str, str]:
    """``["speed=0.5"]`` → ``{"speed": "0.5"}``: the keys checked, the values as typed."""
    result: dict[str, str] = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        key = key.strip()
        if not sep or not keys.match(key):
            made = "letters, digits and _" + (" or -" if keys is SETTING else "")
            raise BtufError(f"{what} {pair!r}: expected key=value with key made of {made}")
        if key in result:
            raise BtufError(f"{what} {key!r} given twice")
        result[key] = value.strip()
    return result


def parse(pairs: list[str] | None, what: str = "--param") -> dict:
    """``["speed=0.5", "name=box"]`` → ``{"speed": 0.5, "name": "box"}``."""
    result: dict = {}
    for key, text in split(pairs, what).items():
        result[key] = parse_value(text)
        if isinstance(result[key], float) and not math.isfinite(result[key]):
            raise BtufError(f"{what} '{key}={text}': {text} is not a finite number")
    return result


def coerce(value, type_name: str, key: str, owner: str):
    """Check a parsed value against a declared type (an int is a fine float)."""
    if type_name == "str":
        return value if isinstance(value, str) else _as_text(value)
    if type_name == "float" and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if type_name == "int" and isinstance(value, int) and not isinstance(value, bool):
        return value
    if type_name == "bool" and isinstance(value, bool):
        return value
    raise BtufError(f"{owner}: parameter {key!r} must be {_A[type_name]}, not {value!r}")


def within(value, declared: dict, owner: str):
    """Check a typed value against a declared parameter's ``choices`` and ``min``/``max``."""
    key, choices = declared["name"], declared.get("choices")
    if choices and value not in choices:
        allowed = ", ".join(_as_text(c) for c in choices)
        raise BtufError(f"{owner}: parameter {key!r} must be one of {allowed}, not {_as_text(value)}")
    low, high = declared.get("min"), declared.get("max")
    if low is not None and value < low:
        raise BtufError(f"{owner}: parameter {key!r} must be at least {low}, not {value}")
    if high is not None and value > high:
        raise BtufError(f"{owner}: parameter {key!r} must be at most {high}, not {value}")
    return value


def _as_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


_A = {"int": "an integer", "float": "a number", "bool": "true or false", "str": "a string"}
