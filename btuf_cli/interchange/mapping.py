"""Which BehaviorTree.CPP node stands for which btuf node, in both directions.

The README's table "BehaviorTree.CPP 4 XML" is this module in words; semantics decide,
not names (btuf's run semantics: README, "Semantics"). Export and import share these
tables, so the two directions cannot drift apart.
"""

from __future__ import annotations

from btuf_cli.interchange.btcpp_builtins import BUILTIN

#: btuf decorator → BT.CPP tag. The last three have no BT.CPP counterpart: they are
#: exported as custom decorators (declared in the file's TreeNodesModel).
DECORATOR_TAGS = {
    "inverter": "Inverter",
    "success-is-failure": "ForceFailure",
    "failure-is-success": "ForceSuccess",
    "success-is-running": "KeepRunningUntilFailure",
    "one-shot": "RunOnce",
    "repeat": "Repeat",
    "retry": "RetryUntilSuccessful",
    "timeout": "Timeout",
    "failure-is-running": "FailureIsRunning",
    "running-is-success": "RunningIsSuccess",
    "running-is-failure": "RunningIsFailure",
}
TAG_DECORATORS = {tag: name for name, tag in DECORATOR_TAGS.items()}

#: btuf's decorators that BT.CPP lacks, with the description their model carries.
CUSTOM_DECORATORS = {
    "FailureIsRunning": "btuf's failure-is-running: FAILURE becomes RUNNING (not a BT.CPP built-in)",
    "RunningIsSuccess": "btuf's running-is-success: RUNNING becomes SUCCESS (not a BT.CPP built-in)",
    "RunningIsFailure": "btuf's running-is-failure: RUNNING becomes FAILURE (not a BT.CPP built-in)",
}

#: The port that carries a counting decorator's ``count``.
COUNT_PORTS = {"repeat": "num_cycles", "retry": "num_attempts"}

#: btuf parameter types → BT.CPP port types, and back.
PORT_TYPES = {"int": "int", "float": "double", "bool": "bool", "str": "std::string"}
TYPE_OF_PORT = {"int": "int", "double": "float", "float": "float", "bool": "bool", "std::string": "str",
                "string": "str", "unsigned int": "int"}

#: BT.CPP 3 names that 4 renamed (its convert_v3_to_v4.py and factory).
V3_NAMES = {"SequenceStar": "SequenceWithMemory", "SubTreePlus": "SubTree",
            "RetryUntilSuccesful": "RetryUntilSuccessful"}

#: Attributes BT.CPP reads as scripts (pre- and post-conditions): btuf has no scripts.
SCRIPT_ATTRIBUTES = ("_failureIf", "_successIf", "_skipIf", "_while", "_onSuccess", "_onFailure", "_onHalted",
                     "_post")

#: Names BT.CPP refuses in an ID, and IDs it reserves.
FORBIDDEN = set(" \t\n\r<>&\"'/\\:*?|.")
RESERVED_IDS = {"Root", "root"}

#: Status numbers of BT.CPP's NodeStatus, by py_trees' names (INVALID is BT.CPP's IDLE).
STATUS_CODES = {"INVALID": 0, "RUNNING": 1, "SUCCESS": 2, "FAILURE": 3}


def category(tag: str) -> str | None:
    """A built-in node's category (Action, Condition, Control, Decorator, SubTree), or None."""
    found = BUILTIN.get(tag)
    return found[0] if found else None


def parallel_tags(policy, children: int) -> dict:
    """A btuf parallel policy as BT.CPP Parallel ports (success_count, failure_count)."""
    if policy in (None, "all"):
        return {"success_count": "-1", "failure_count": "1"}
    if policy == "one":
        return {"success_count": "1", "failure_count": "1"}
    return {"success_count": str(policy), "failure_count": str(max(children - int(policy) + 1, 1))}


def parallel_policy(success: int, failure: int, children: int):
    """BT.CPP Parallel counts (negative ones count from the number of children, as in BT.CPP)
    as a btuf policy, or None when btuf has none that behaves the same."""
    if success < 0:
        success = children + 1 + success
    if failure < 0:
        failure = children + 1 + failure
    if success < 1 or failure < 1 or success > children:
        return None
    if success == children:
        return "all"  # any failure makes success impossible, whatever failure_count says
    if success == 1 and failure == 1:
        return "one"
    if failure >= children - success + 1:
        return success  # BT.CPP fails once success is impossible: btuf's threshold M
    return None


def is_model_name(name: str) -> bool:
    return bool(name) and name not in RESERVED_IDS and not (set(name) & FORBIDDEN) and name[0] not in "0123456789"
