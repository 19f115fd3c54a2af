"""Loading an export with the real BehaviorTree.CPP parser (``behaviortreepy``, optional).

Every action, condition and custom decorator is registered from the file's own
TreeNodesModel. behaviortreepy 0.1.4 registers Python nodes by name only
(``register_simple_action/condition/stateful_action/decorator`` take no port list), and
BT.CPP refuses any port a registered node does not declare, so the ports of those
nodes are taken out of the text BT.CPP loads (they are checked against the model here
instead). Built-in nodes keep their ports, which BT.CPP checks and converts.
"""

from __future__ import annotations

from btuf_cli.errors import BtufError

#: BT.CPP categories that behaviortreepy can register from Python.
REGISTRABLE = ("Action", "Condition", "Decorator")


def models(xml_text: str) -> dict:
    """ID → (category, [port names]) of the file's TreeNodesModel."""
    import defusedxml.ElementTree as ET

    root = ET.fromstring(xml_text)
    found: dict = {}
    for model in root.iter("TreeNodesModel"):
        for entry in model:
            ports = [p.get("name") for p in entry if p.tag.endswith("_port")]
            found[entry.get("ID")] = (entry.tag, ports)
    return found


def loadable(xml_text: str, declared: dict) -> str:
    """The text BT.CPP can load with port-less Python nodes; BtufError for a port the model lacks."""
    import defusedxml.ElementTree as ET
    from xml.etree.ElementTree import tostring

    root = ET.fromstring(xml_text)
    changed = False
    for element in root.iter():
        entry = declared.get(element.tag)
        if entry is None or entry[0] not in REGISTRABLE or element.tag == "TreeNodesModel":
            continue
        for key in [k for k in element.keys() if k[:1].isalpha() and k != "name"]:
            if key not in entry[1]:
                raise BtufError(f"<{element.tag} {key}=…>: the TreeNodesModel declares no port {key!r}")
            del element.attrib[key]
            changed = True
    return tostring(root, encoding="unicode") if changed else xml_text


def factory(declared: dict, action=None, condition=None, decorator=None):
    """A BT.CPP factory with the file's own models registered: ``action(node)`` and
    ``condition(node)`` return a NodeStatus (an action's is asked on start and while
    running), ``decorator(status, node)`` maps its child's status."""
    try:
        import behaviortreepy as bt
    except ImportError:
        raise BtufError("checking with BehaviorTree.CPP needs behaviortreepy (pip install behaviortreepy)") from None
    made = bt.BehaviorTreeFactory()
    done = action or (lambda node: bt.NodeStatus.SUCCESS)
    for name, (category, _ports) in sorted(declared.items()):
        if category == "Action":
            made.register_simple_stateful_action(name, done, done, None)
        elif category == "Condition":
            made.register_simple_condition(name, condition or (lambda node: bt.NodeStatus.SUCCESS))
        elif category == "Decorator":
            made.register_simple_decorator(name, decorator or (lambda status, node: status))
    return made


def check(xml_text: str) -> None:
    """Load the text with BT.CPP; BtufError with BT.CPP's own message if it refuses."""
    declared = models(xml_text)
    made = factory(declared)
    try:
        made.create_tree_from_text(loadable(xml_text, declared))
    except RuntimeError as exc:
        raise BtufError(f"BehaviorTree.CPP refuses it: {' '.join(str(exc).split())}", 1) from None
