"""The XML btuf writes: a few plain elements and their text, deterministic to the byte.

Written by hand rather than through ElementTree so that the bytes are fixed: two styles,
Groot2's for tree files (declaration, two-space indent) and tinyxml2's as BT.CPP's
``WriteTreeToXML`` prints it into ``.btlog`` files (four-space indent, ``&apos;``).
Parsing always goes through a maintained parser (``btcpp_import``).
"""

from __future__ import annotations

COMMENT = "!--"


class Element:
    """One element: ``attrs`` as (name, value) pairs in the order written; ``node`` is the btuf
    node it stands for, ``mirror`` says it is a wrapper of that node ("same" or "reset")."""

    __slots__ = ("tag", "attrs", "children", "text", "node", "mirror")

    def __init__(self, tag: str, attrs=None, children=None, text: str | None = None, node: str | None = None,
                 mirror: str | None = None):
        self.tag, self.attrs, self.children = tag, list(attrs or ()), list(children or ())
        self.text, self.node, self.mirror = text, node, mirror

    def get(self, name: str, default=None):
        for key, value in self.attrs:
            if key == name:
                return value
        return default


_ATTR = str.maketrans({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "\n": "&#10;", "\r": "&#13;",
                       "\t": "&#9;"})
_ATTR_TINYXML = str.maketrans({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&apos;"})
_TEXT = str.maketrans({"&": "&amp;", "<": "&lt;", ">": "&gt;"})


def write(root: Element, *, indent: str = "  ", declaration: bool = True, tinyxml: bool = False) -> str:
    """The text of ``root`` and everything under it, one element a line."""
    table = _ATTR_TINYXML if tinyxml else _ATTR
    out: list[str] = ['<?xml version="1.0" encoding="UTF-8"?>\n'] if declaration else []

    def emit(element: Element, depth: int) -> None:
        pad = indent * depth
        if element.tag == COMMENT:
            out.append(f"{pad}<!-- {element.text} -->\n")
            return
        attrs = "".join(f' {k}="{str(v).translate(table)}"' for k, v in element.attrs)
        if element.children:
            out.append(f"{pad}<{element.tag}{attrs}>\n")
            for child in element.children:
                emit(child, depth + 1)
            out.append(f"{pad}</{element.tag}>\n")
        elif element.text:
            out.append(f"{pad}<{element.tag}{attrs}>{element.text.translate(_TEXT)}</{element.tag}>\n")
        else:
            out.append(f"{pad}<{element.tag}{attrs}/>\n")

    emit(root, 0)
    return "".join(out)
