"""Data from files a user hands btuf (results files, demonstrations, traces, trees, learned
skills): parsed without a crash whatever the bytes, then checked field by field, so that
anything wrong is one line naming the file and the field (exit 2), never exit 3 and never
a value taken on trust.

JSON keeps NaN, Infinity and numbers too large for a float (1e999, or a whole number of
more digits than Python converts, 4300) as non-finite floats, so that the field checks
refuse them by name; nesting deeper than Python's recursion allows is refused at once.
Pure Python and cheap: the edit commands read trees through it.
"""

from __future__ import annotations

import json
import math

from btuf_cli.errors import BtufError


def _whole(text: str):
    try:
        return int(text)
    except ValueError:  # more digits than int() converts: as large as 1e999
        return float(text)


def json_value(text: str | bytes, where: str):
    """One JSON document (a line of a JSON Lines file); BtufError ``WHERE: …`` otherwise."""
    try:
        return json.loads(text, parse_int=_whole)
    except RecursionError:
        raise BtufError(f"{where}: nested too deeply") from None
    except UnicodeDecodeError:
        raise BtufError(f"{where}: not UTF-8 text") from None
    except ValueError as exc:
        raise BtufError(f"{where}: not JSON ({getattr(exc, 'msg', exc)})") from None


def toml_doc(text: str, where: str) -> dict:
    """A TOML document; BtufError ``WHERE: not valid TOML: …`` otherwise."""
    import tomllib

    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BtufError(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:
        raise BtufError(f"{where}: not valid TOML: nested too deeply") from None
    except ValueError:  # a whole number of more digits than int() converts
        raise BtufError(f"{where}: not valid TOML: a number of too many digits") from None


def shown(value) -> str:
    """A value as an error message quotes it: short, on one line."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def said(value: str) -> str:
    """A name from a file as one line says it: itself where printable, else quoted."""
    return value if isinstance(value, str) and value.isprintable() else shown(value)


def finite_data(value) -> bool:
    """Whether every number in JSON-like data is finite (walked without recursion)."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, float) and not math.isfinite(item):
            return False
        if isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
    return True


def fields(item, at: str, required: tuple, optional: tuple = ()) -> dict:
    """``item`` as a JSON object with exactly the ``required`` fields and maybe ``optional`` ones."""
    if not isinstance(item, dict):
        raise BtufError(f"{at}: not a JSON object ({shown(item)})")
    for key in required:
        if key not in item:
            raise BtufError(f"{at}: no field {key!r}")
    for key in item:
        if key not in required and key not in optional:
            raise BtufError(f"{at}: unknown field {shown(key)}")
    return item


def is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def whole(value, at: str, low: int | None = 0, high: int | None = None) -> int:
    """A whole number from ``low`` to ``high`` (None: no end there)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise BtufError(f"{at}: not a finite number")
    if not isinstance(value, int) or isinstance(value, bool):
        raise BtufError(f"{at}: {shown(value)} is not a whole number")
    if (low is not None and value < low) or (high is not None and value > high):
        span = f"{low} to {high}" if low is not None and high is not None else (
            f"at least {low}" if low is not None else f"at most {high}")
        raise BtufError(f"{at}: {value} is out of range ({span})")
    return value


def number(value, at: str, low: float | None = None) -> float:
    """A finite number, at least ``low``."""
    if isinstance(value, float) and not math.isfinite(value):
        raise BtufError(f"{at}: not a finite number")
    if not is_number(value):
        raise BtufError(f"{at}: {shown(value)} is not a number")
    if low is not None and value < low:
        raise BtufError(f"{at}: {value:g} is below {low:g}")
    return float(value)


def numbers(value, at: str, count: int | None = None) -> tuple:
    """A list of ``count`` finite numbers (any length when None)."""
    if not isinstance(value, list) or (count is not None and len(value) != count):
        size = f"{count} " if count is not None else ""
        raise BtufError(f"{at}: {shown(value)} is not a list of {size}numbers")
    return tuple(number(v, f"{at}[{i}]") for i, v in enumerate(value))


def text(value, at: str, none: bool = False) -> str | None:
    """A string (or None, where ``none``)."""
    if value is None and none:
        return None
    if not isinstance(value, str):
        raise BtufError(f"{at}: {shown(value)} is not a string")
    return value


def flag(value, at: str, none: bool = False) -> bool | None:
    """true or false (or null, where ``none``)."""
    if value is None and none:
        return None
    if not isinstance(value, bool):
        raise BtufError(f"{at}: {shown(value)} is not true or false")
    return value


def choice(value, at: str, options: tuple):
    if not isinstance(value, str) or value not in options:
        raise BtufError(f"{at}: {shown(value)} is not one of {', '.join(options)}")
    return value
