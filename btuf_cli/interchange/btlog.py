"""A run's trace as a Groot2 log: BehaviorTree.CPP's FileLogger2 format (``.btlog``).

Layout (../shared/btcpp/GROOT2.md, from bt_file_logger_v2.cpp), little-endian::

    "BTCPP4-FileLogger2" | u8 1 | i32 N | N bytes of XML | i64 t0 (µs since the epoch)
    then 9 bytes a record: u48 µs since t0 | u16 node uid | u8 status (0 IDLE … 3 FAILURE)

The XML is what BT.CPP's ``WriteTreeToXML(tree, true, true)`` writes: one <BehaviorTree>
per subtree instance with its ``_fullpath``, every node with ``name`` and ``_uid`` (numbered
from 1 depth first, a subtree's nodes right after its <SubTree>), and a TreeNodesModel
that includes BT.CPP's built-in models. Records are the trace's status changes, one each,
at the trace's *simulated* time; the clock starts at 0 (the epoch), so that the same run
gives the same bytes. The wrappers BT.CPP has and btuf's file does not (the SubTree that
calls an attached branch, the ForceFailure around the reset Idler) get the status they
would have.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from btuf_cli.errors import BtufError
from btuf_cli.interchange import mapping
from btuf_cli.interchange.btcpp_builtins import BUILTIN
from btuf_cli.interchange.btcpp_xml import Export, _port
from btuf_cli.interchange.xmltext import Element, write

MAGIC = b"BTCPP4-FileLogger2"
VERSION = 1
LONGEST = 2 ** 48 - 1  # µs after the start that a record's 6-byte offset holds (8.9 years)
MAX_UID = 0xFFFF


@dataclass
class Numbered:
    """The log's XML and which uid stands for which btuf node."""

    xml: str
    uid_of: dict  # btuf node id → uid
    mirrors: dict  # btuf node id → [(uid, "same" | "reset")]: wrappers that follow the node


def numbered(result: Export) -> Numbered:
    """The export as BT.CPP's WriteTreeToXML numbers and prints it."""
    uid_of: dict = {}
    mirrors: dict = {}
    instances: list[Element] = []
    counter = [0]

    def number(element: Element, prefix: str) -> Element:
        counter[0] += 1
        uid = counter[0]
        if uid > MAX_UID:
            raise BtufError(f"the tree has more than {MAX_UID} BT.CPP nodes: a .btlog numbers them in 16 bits")
        if element.mirror is not None:
            mirrors.setdefault(element.node, []).append((uid, element.mirror))
        elif element.node is not None:
            uid_of[element.node] = uid
        if element.tag == "SubTree":
            tree_id = element.get("ID")
            path = f"{prefix}/{tree_id}::{uid}" if prefix else f"{tree_id}::{uid}"
            out = Element("SubTree", [("ID", tree_id), ("_fullpath", path), ("_uid", str(uid))])
            instance = Element("BehaviorTree", [("ID", tree_id), ("_fullpath", path)])
            instances.append(instance)
            instance.children.append(number(result.trees[tree_id].children[0], path))
            return out
        ports = [(k, v) for k, v in element.attrs if k[:1].isalpha() and k != "name"]
        out = Element(element.tag, [("name", element.get("name", element.tag)), ("_uid", str(uid))] + ports)
        out.children = [number(child, prefix) for child in element.children]
        return out

    main = Element("BehaviorTree", [("ID", result.main), ("_fullpath", "")])
    instances.append(main)
    main.children.append(number(result.trees[result.main].children[0], ""))
    models = {e.get("ID"): e for e in result.models}
    for tag, (category, ports) in BUILTIN.items():
        models.setdefault(tag, Element(category, [("ID", tag)], [_port(*p) for p in ports]))
    model = Element("TreeNodesModel", children=[models[k] for k in sorted(models)])
    root = Element("root", [("BTCPP_format", "4")], instances + [model])
    return Numbered(write(root, indent="    ", declaration=False, tinyxml=True), uid_of, mirrors)


def changes(lines) -> list[tuple]:
    """Trace lines (dicts, as ``btuf run --trace`` writes them) as (time, node, new, group)."""
    return [(line.get("time", 0.0), line["node"], line["new"], (line.get("episode"), line.get("run")))
            for line in lines]


def records(log: Numbered, steps) -> tuple[list[tuple], list[str]]:
    """(offset µs, uid, status) for each (time, node, new, group) status change, wrappers
    after their node; and the node ids the tree lacks. Groups (episodes, runs) follow one
    another in time."""
    out: list[tuple] = []
    unknown: list[str] = []
    last: dict = {}
    base, previous, group = 0, 0, None
    for time, node, new, key in steps:
        raw = round(float(time) * 1_000_000)
        if key != group:
            group = key
            if out and raw + base < previous:
                base = previous + 1000 - raw  # the next run starts 1 ms after the last change of this one
        offset = max(raw + base, previous)
        if offset > LONGEST:
            raise BtufError(f"the trace spans more than {LONGEST // 1_000_000} s of simulated time, "
                            "more than a Groot2 log holds")
        previous = offset
        uid = log.uid_of.get(node)
        if uid is None:
            if node not in unknown:
                unknown.append(node)
            continue
        status = mapping.STATUS_CODES[new]
        out.append((offset, uid, status))
        last[uid] = status
        for wrapper, rule in log.mirrors.get(node, ()):
            mirrored = status if rule == "same" or status in (0, 1) else 3  # ForceFailure: done means FAILURE
            if last.get(wrapper) != mirrored:
                out.append((offset, wrapper, mirrored))
                last[wrapper] = mirrored
    return out, unknown


def encode(xml: str, entries: list[tuple], t0_us: int = 0) -> bytes:
    data = xml.encode("utf-8")
    head = MAGIC + bytes([VERSION]) + struct.pack("<i", len(data)) + data + struct.pack("<q", t0_us)
    body = b"".join(off.to_bytes(6, "little") + struct.pack("<HB", uid, status) for off, uid, status in entries)
    return head + body


def checked_path(path) -> None:
    """BT.CPP's FileLogger2 (and Groot2's file dialog) want the .btlog suffix."""
    if not str(path).endswith(".btlog"):
        raise BtufError(f"{path}: a Groot2 log must end in .btlog")


def write_run(path, document, registry, results: list) -> list[str]:
    """``btuf run --btlog``: the runs' traces (``results`` of ``btuf run``) as one Groot2 log
    of ``document``'s export; the node ids of the trace that the tree lacks."""
    from btuf_cli.interchange import btcpp_xml

    lines = [line for data in results for line in data.get("trace", ())]
    return write_log(path, btcpp_xml.export(document, registry), changes(lines))


def write_log(path, result: Export, steps) -> list[str]:
    """Write the log of ``steps`` (see ``records``) for ``result``; the node ids the tree lacks."""
    from btuf_cli.document.store import write_atomic

    log = numbered(result)
    entries, unknown = records(log, steps)
    write_atomic(path, encode(log.xml, entries))
    return unknown
