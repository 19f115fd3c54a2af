"""Groot2 run logs (`.btlog`, BT.CPP's FileLogger2 format): written by `btuf run --btlog` and
`btuf export --trace`, read back by a decoder of this test, and compared with the log
BehaviorTree.CPP's own FileLogger writes for the same tree and statuses."""

from __future__ import annotations

import json
import struct
import time
import xml.etree.ElementTree as ET

import pytest
from typer.testing import CliRunner

from btcpp_replay import Script, btuf_replay
from btuf_cli.document import edits, store
from btuf_cli.cli import app
from btuf_cli.interchange import btcpp_check, btcpp_xml, btlog
from btuf_cli.plugins.registry import registry_cached
from test_btcpp_export import _random_script, with_alternative

bt = pytest.importorskip("behaviortreepy")
runner = CliRunner()
STATUS = {0: "INVALID", 1: "RUNNING", 2: "SUCCESS", 3: "FAILURE", 4: "SKIPPED"}


def btuf(*args):
    return runner.invoke(app, [str(a) for a in args])


def decode(data: bytes):
    """The test's own reader of the layout in ../shared/btcpp/GROOT2.md: header, XML, records."""
    assert data[:18] == b"BTCPP4-FileLogger2"
    version = data[18]
    (length,) = struct.unpack_from("<i", data, 19)
    xml = data[23:23 + length].decode("utf-8")
    (t0,) = struct.unpack_from("<q", data, 23 + length)
    body = data[31 + length:]
    assert len(body) % 9 == 0, "a partial record"
    records = [(int.from_bytes(body[i:i + 6], "little"), *struct.unpack_from("<HB", body, i + 6))
               for i in range(0, len(body), 9)]
    return version, xml, t0, records


def uids_of(export_text: str) -> dict:
    """uid → the btuf node id (or "wrapper") of each element of an export, numbered as
    BT.CPP does: from 1, depth first, a subtree's nodes right after its <SubTree>."""
    root = ET.fromstring(export_text)
    trees = {t.get("ID"): t[0] for t in root.findall("BehaviorTree")}
    found: dict = {}

    def walk(element):
        found[len(found) + 1] = element.get("_btuf_id") or "wrapper"
        if element.tag == "SubTree":
            walk(trees[element.get("ID")])
        for child in element:
            walk(child)

    walk(trees[root.get("main_tree_to_execute")])
    return found


def tree_part(xml: str) -> list:
    """The <BehaviorTree> elements of a log's XML as nested (tag, attributes, children)."""
    def shape(element):
        return element.tag, dict(element.attrib), [shape(c) for c in element]

    return [shape(t) for t in ET.fromstring(xml).findall("BehaviorTree")]


@pytest.fixture(scope="module")
def registry():
    return registry_cached()


def run_with_trace(tree, seed=12):
    status = _random_script(seed)
    return btuf_replay(tree, lambda node, tick: status(tree, node, tick), max_ticks=60)


def test_a_log_reads_back_as_the_trace(registry):
    tree = with_alternative()
    trace = run_with_trace(tree).trace
    export = btcpp_xml.export(tree, registry)
    log = btlog.numbered(export)
    entries, unknown = btlog.records(log, btlog.changes(trace))
    version, xml, t0, records = decode(btlog.encode(log.xml, entries))
    assert (version, t0, unknown) == (1, 0, [])
    node_of = uids_of(btcpp_xml.to_text(export))
    ours = [(node_of[uid], STATUS[status]) for _, uid, status in records if node_of[uid] != "wrapper"]
    assert ours == [(line["node"], line["new"]) for line in trace]
    assert [off for off, _, _ in records] == sorted(off for off, _, _ in records)
    times = {round(line["time"] * 1e6) for line in trace}
    assert {off for off, _, _ in records} <= times  # simulated time, in µs
    wrappers = [(uid, STATUS[status]) for _, uid, status in records if node_of[uid] == "wrapper"]
    assert wrappers  # the SubTree call and the reset's ForceFailure follow their nodes


def test_the_log_matches_bt_cpps_own_file_logger(tmp_path, registry):
    """Header, XML (uids, names, paths, models) and record layout as BT.CPP's FileLogger2 writes
    them for the same tree, ticked with the same statuses."""
    tree = with_alternative()
    tree, _ = edits.add_node(tree, "retry", into="S1", params={"count": 2})
    tree, _ = edits.add_leaf(tree, "action", "Idler", into="d1")
    original = run_with_trace(tree)
    export = btcpp_xml.export(tree, registry)
    text = btcpp_xml.to_text(export)
    log = btlog.numbered(export)
    entries, _ = btlog.records(log, btlog.changes(original.trace))
    mine = decode(btlog.encode(log.xml, entries))

    node_of = uids_of(text)
    script = Script(original.trace).status
    tick = [0]

    def leaf(node):
        return getattr(bt.NodeStatus, script(node_of[node.uid()], tick[0]))

    declared = btcpp_check.models(text)
    loaded = btcpp_check.factory(declared, action=leaf, condition=leaf).create_tree_from_text(text)
    logger = bt.FileLogger(loaded, str(tmp_path / "bt.btlog"))
    status = bt.NodeStatus.RUNNING
    while status == bt.NodeStatus.RUNNING and tick[0] < 60:
        tick[0] += 1
        status = loaded.tick_exactly_once()
    time.sleep(0.05)  # FileLogger2's writer thread takes queued records every 10 ms; flush() does not wait
    logger.flush()
    del logger
    theirs = decode((tmp_path / "bt.btlog").read_bytes())

    assert mine[0] == theirs[0] == 1  # the version byte
    assert tree_part(mine[1]) == tree_part(theirs[1])  # every node: tag, name, _uid, ports; _fullpath
    models_at = mine[1].index("<TreeNodesModel>")
    assert mine[1][:models_at] == theirs[1][:models_at]  # to the byte (no node here has two ports)
    models = {m.get("ID"): m for m in ET.fromstring(mine[1]).find("TreeNodesModel")}
    for model in ET.fromstring(theirs[1]).find("TreeNodesModel"):
        ours = models[model.get("ID")]  # every model BT.CPP writes is in btuf's log
        assert ours.tag == model.tag
        ports = [(p.tag, p.get("name"), p.get("default"), p.text) for p in model]
        if model.get("ID") in declared:  # behaviortreepy registers Python nodes without ports
            assert ports == []
        else:
            assert [(p.tag, p.get("name"), p.get("default"), p.text) for p in ours] == ports
    assert {m for m in models if m not in {x.get("ID") for x in ET.fromstring(theirs[1]).find("TreeNodesModel")}} \
        <= {"TryCatch"}  # BT.CPP 4.10 has TryCatch; behaviortreepy's bundled BT.CPP predates it

    uids = {int(e.get("_uid")) for e in ET.fromstring(mine[1]).iter() if e.get("_uid")}
    for _, records, _ in ((None, mine[3], None), (None, theirs[3], None)):
        assert {uid for _, uid, _ in records} <= uids and {s for _, _, s in records} <= {0, 1, 2, 3}

    def leaf_history(records):
        """Each leaf's statuses in order, returns to IDLE and repeats left out: BT.CPP logs a
        condition every tick and resets finished nodes to IDLE, btuf's trace only changes."""
        seen: dict = {}
        for _, uid, status in records:
            node = node_of[uid]
            if node in tree.nodes and tree.nodes[node].is_leaf and status != 0:
                history = seen.setdefault(node, [])
                if not history or history[-1] != status:
                    history.append(status)
        return seen

    assert leaf_history(mine[3]) == leaf_history(theirs[3])


def test_run_btlog_and_export_trace_write_the_same_bytes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert btuf("new", "t.toml").exit_code == 0
    assert btuf("add-condition", "t.toml", "FactHolds").exit_code == 0
    assert btuf("add-action", "t.toml", "Wait", "-p", "ticks=2").exit_code == 0
    assert btuf("add-action", "t.toml", "SetFact").exit_code == 0
    result = btuf("run", "t.toml", "--simulator", "null", "--trace", "t.jsonl", "--btlog", "t.btlog")
    assert result.exit_code == 0
    trace = [json.loads(line) for line in (tmp_path / "t.jsonl").read_text().splitlines()]
    version, xml, t0, records = decode((tmp_path / "t.btlog").read_bytes())
    node_of = uids_of((btuf("export", "t.toml").stdout))
    assert [(node_of[u], STATUS[s]) for _, u, s in records if node_of[u] != "wrapper"] == \
        [(line["node"], line["new"]) for line in trace]
    assert btuf("export", "t.toml", "--trace", "t.jsonl", "-o", "again.btlog").exit_code == 0
    assert (tmp_path / "again.btlog").read_bytes() == (tmp_path / "t.btlog").read_bytes()
    assert btuf("run", "t.toml", "--simulator", "null", "--btlog", "t.btlog").exit_code == result.exit_code
    assert (tmp_path / "again.btlog").read_bytes() == (tmp_path / "t.btlog").read_bytes()  # same run, same bytes


def test_several_runs_follow_one_another_in_the_log(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert btuf("new", "t.toml").exit_code == 0
    assert btuf("add-action", "t.toml", "Wait", "-p", "ticks=2").exit_code == 0
    btuf("run", "t.toml", "--simulator", "null", "--episodes", "3", "--trace", "t.jsonl", "--btlog", "t.btlog")
    trace = [json.loads(line) for line in (tmp_path / "t.jsonl").read_text().splitlines()]
    _, _, _, records = decode((tmp_path / "t.btlog").read_bytes())
    offsets = [off for off, _, _ in records]
    assert offsets == sorted(offsets) and len({line["episode"] for line in trace}) == 3
    assert offsets[-1] > max(round(line["time"] * 1e6) for line in trace)  # later episodes come later


def test_run_btlog_bad_name_is_refused_before_running(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert btuf("new", "t.toml").exit_code == 0
    history = (tmp_path / ".t.toml.history").read_bytes()
    result = btuf("run", "t.toml", "--simulator", "null", "--btlog", "t.log")
    assert result.exit_code == 2 and "must end in .btlog" in result.stderr and result.stderr.count("\n") == 1
    assert (tmp_path / ".t.toml.history").read_bytes() == history and not (tmp_path / "t.log").exists()


def test_export_trace_of_another_tree_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.jsonl").write_text('{"tick":1,"time":0.0,"node":"zz9","old":"INVALID","new":"RUNNING"}\n')
    assert btuf("new", "t.toml").exit_code == 0
    result = btuf("export", "t.toml", "--trace", "t.jsonl", "-o", "t.btlog")
    assert result.exit_code == 2 and "is it the trace of another tree" in result.stderr
    assert not (tmp_path / "t.btlog").exists()


def test_too_many_nodes_for_16_bit_uids():
    tree = edits.new_free("big")
    nodes = {}
    for i in range(70000):
        nodes[f"a{i}"] = store.Node(f"a{i}", "action", "Wait")
    tree = tree.with_nodes({**nodes, "R0": store.Node("R0", "sequence", "s", tuple(nodes), memory=True)})
    with pytest.raises(Exception, match="more than 65535"):
        btlog.numbered(btcpp_xml.export(tree))
