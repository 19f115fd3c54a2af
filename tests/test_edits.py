"""Pure edit operations on the plain document model."""

from __future__ import annotations

import pytest

from btuf_cli.document import edits, store
from btuf_cli.errors import BtufError
from btuf_cli.document.model import Tree, validate


def children(tree: Tree, node_id: str) -> list[str]:
    return list(tree.nodes[node_id].children)


def guided() -> Tree:
    return edits.new_guided("t")


def test_new_guided_is_algorithm_4():
    tree = guided()
    assert children(tree, "R0") == ["S0", "I0"]
    assert children(tree, "S0") == ["F0", "I1"]
    assert children(tree, "F0") == ["S1"]
    assert children(tree, "S1") == []
    assert tree.nodes["I0"].name == tree.nodes["I1"].name == "Idler"
    assert tree.nodes["R0"].kind == "fallback" and tree.nodes["S0"].kind == "sequence"
    validate(tree)


def test_conditions_go_before_s1_and_actions_into_s1():
    tree, (c1,) = edits.add_leaf(guided(), "condition", "Goal?")
    tree, (a1,) = edits.add_leaf(tree, "action", "Reach")
    tree, (a2,) = edits.add_leaf(tree, "action", "Lift")
    tree, (a3,) = edits.add_leaf(tree, "action", "Grasp", at=1)
    tree, (c2,) = edits.add_leaf(tree, "condition", "Other", at=0)
    assert children(tree, "F0") == [c2, c1, "S1"]
    assert children(tree, "S1") == [a1, a3, a2]
    assert tree.nodes[c1].name == "Goal"  # the ? is display only


def test_at_out_of_range_is_an_error():
    tree, _ = edits.add_leaf(guided(), "action", "Reach")
    with pytest.raises(BtufError, match="out of range"):
        edits.add_leaf(tree, "action", "Lift", at=2)
    with pytest.raises(BtufError, match="out of range"):
        edits.add_leaf(tree, "action", "Lift", at=-1)
    with pytest.raises(BtufError, match="out of range"):
        edits.add_leaf(tree, "condition", "C", at=1)


def test_params_are_stored_typed():
    tree, (a1,) = edits.add_leaf(guided(), "action", "Reach", {"speed": 0.5, "n": 2, "fast": True, "tag": "x"})
    assert dict(tree.nodes[a1].params) == {"speed": 0.5, "n": 2, "fast": True, "tag": "x"}
    again = store.loads(store.dumps(tree))
    assert dict(again.nodes[a1].params) == {"speed": 0.5, "n": 2, "fast": True, "tag": "x"}
    assert isinstance(again.nodes[a1].params["n"], int)


def test_plugin_prefix_is_kept_apart_from_the_name():
    tree, (a1,) = edits.add_leaf(guided(), "action", "pybullet:Reach")
    assert tree.nodes[a1].name == "Reach" and tree.nodes[a1].plugin == "pybullet"


def test_chain_builds_fallback_condition_sequence_and_prints_branch_first():
    tree, _ = edits.add_leaf(guided(), "action", "Reach")
    tree, created = edits.chain(tree, "ObstacleRemoved?", [("RemoveObstacle", {}), ("Wait", {})], at=0)
    branch, cond, seq, *acts = created
    assert branch.startswith("bc") and cond.startswith("c") and seq.startswith("bs")
    assert children(tree, branch) == [cond, seq]
    assert children(tree, seq) == acts
    assert children(tree, "S1")[0] == branch
    assert tree.nodes[branch].kind == "fallback" and tree.nodes[seq].kind == "sequence"


def test_chain_replace_anywhere_gives_unlimited_depth():
    tree, (a1,) = edits.add_leaf(guided(), "action", "Grasp")
    tree, (b1, _, _, inner) = edits.chain(tree, "Grasped", [("Grasp", {})], replace_target=a1)
    assert a1 not in tree.nodes
    assert children(tree, "S1") == [b1]
    tree, (b2, *_rest) = edits.chain(tree, "Reached", [("Reach", {})], replace_target=inner)
    tree, (b3, *_rest) = edits.chain(tree, "Near", [("Approach", {})], replace_target=b2)
    assert tree.depth() == 9  # R0 S0 F0 S1 bc bs bc bs action
    assert b2 not in tree.nodes and b3 in tree.nodes
    validate(tree)


def test_chain_refuses_to_replace_conditions_and_structure():
    tree, (c1,) = edits.add_leaf(guided(), "condition", "Goal")
    with pytest.raises(BtufError, match="action or a branch"):
        edits.chain(tree, "X", [("Y", {})], replace_target=c1)
    with pytest.raises(BtufError, match="action or a branch"):
        edits.chain(tree, "X", [("Y", {})], replace_target="S1")
    with pytest.raises(BtufError, match="at least one"):
        edits.chain(tree, "X", [])


def test_add_inside_chained_branch():
    tree, (b1, c1, s1, a1) = edits.chain(guided(), "Removed", [("Remove", {})])
    tree, (a2,) = edits.add_leaf(tree, "action", "Wait", into=b1)
    tree, (c2,) = edits.add_leaf(tree, "condition", "Also", into=b1, at=0)
    assert children(tree, b1) == [c2, c1, s1]
    assert children(tree, s1) == [a1, a2]


def test_ids_are_never_reused():
    tree, (a1,) = edits.add_leaf(guided(), "action", "A")
    tree, _ = edits.remove(tree, a1)
    tree, (a2,) = edits.add_leaf(tree, "action", "B")
    assert a1 == "a1" and a2 == "a2"


def test_ids_stay_when_others_change():
    tree, (a1,) = edits.add_leaf(guided(), "action", "A")
    tree, (a2,) = edits.add_leaf(tree, "action", "B")
    tree, _ = edits.add_leaf(tree, "action", "C", at=0)
    tree, _ = edits.remove(tree, a1)
    assert tree.nodes[a2].name == "B"


def test_remove_branches_in_full_and_refuse_structure():
    tree, (b1, c1, s1, a1) = edits.chain(guided(), "X", [("Y", {})])
    with pytest.raises(BtufError, match="remove the branch bc1"):
        edits.remove(tree, s1)
    for structural in ("R0", "S0", "F0", "S1", "I0", "I1"):
        with pytest.raises(BtufError, match="cannot be removed"):
            edits.remove(tree, structural)
    tree, _ = edits.remove(tree, b1)
    assert not {b1, c1, s1, a1} & set(tree.nodes)
    validate(tree)


def test_targets_accept_unique_names():
    tree, (a1,) = edits.add_leaf(guided(), "action", "Reach")
    tree, (c1,) = edits.add_leaf(tree, "condition", "Placed")
    assert edits.resolve(tree, "Placed?").id == c1
    tree, _ = edits.add_leaf(tree, "action", "Reach")
    with pytest.raises(BtufError, match="give an id"):
        edits.resolve(tree, "Reach")


def test_attach_copies_behaviour_before_reset_idler():
    other, _ = edits.add_leaf(edits.new_guided("further"), "action", "PlaceFurther")
    other, _ = edits.add_leaf(other, "condition", "Placed")
    tree, (a1,) = edits.add_leaf(guided(), "action", "Reach")
    tree, (p1,) = edits.attach(tree, other, "further", "trees/further.toml")
    assert children(tree, "R0") == ["S0", p1, "I0"]
    branch = tree.nodes[p1]
    assert branch.role == "attached" and branch.source == "trees/further.toml" and branch.label == "further"
    names = sorted(n.name for n in tree.nodes.values() if n.is_leaf)
    assert names == ["Idler", "Idler", "Idler", "PlaceFurther", "Placed", "Reach"]
    # A second attach goes after the first; --at 0 puts one first.
    tree, (p2,) = edits.attach(tree, other, "again", "x.toml")
    tree, (p3,) = edits.attach(tree, other, "first", "y.toml", at=0)
    assert children(tree, "R0") == ["S0", p3, p1, p2, "I0"]
    # Nodes inside attached branches are editable.
    tree, (a9,) = edits.add_leaf(tree, "action", "Wait", into=p1)
    goal = [c for c in children(tree, p1) if tree.nodes[c].role == "goal"][0]
    assert a9 in children(tree, children(tree, goal)[-1])
    validate(tree)


def test_free_tree_and_add_node():
    tree = edits.new_free("f", "fallback")
    assert tree.structure == "free" and children(tree, "R0") == []
    tree, (sq,) = edits.add_node(tree, "sequence", into="R0")
    tree, (pl,) = edits.add_node(tree, "parallel", into="R0", policy="2")
    tree, (dec,) = edits.add_node(tree, "inverter", into=sq)
    tree, (a1,) = edits.add_leaf(tree, "condition", "Ready", into=dec)
    with pytest.raises(BtufError, match="one child"):
        edits.add_leaf(tree, "action", "X", into=dec)
    with pytest.raises(BtufError, match="--in"):
        edits.add_leaf(tree, "action", "X")
    with pytest.raises(BtufError, match="unknown node kind"):
        edits.add_node(tree, "sequense", into="R0")
    with pytest.raises(BtufError, match="needs --count"):
        edits.add_node(tree, "retry", into="R0")
    tree, (r,) = edits.add_node(tree, "retry", into=pl, params={"count": 3})
    assert tree.nodes[pl].policy == 2 and tree.nodes[r].params == {"count": 3}
    assert tree.nodes[sq].keeps_memory and not tree.nodes["R0"].keeps_memory
    tree, _ = edits.remove(tree, sq)  # free trees have no protected scaffold
    validate(tree)


def test_memory_defaults_match_run_semantics():
    tree = guided()
    assert tree.nodes["R0"].keeps_memory  # the reset Idler is not pre-empted
    assert tree.nodes["S0"].keeps_memory
    assert not tree.nodes["F0"].keeps_memory  # conditions re-checked every tick
    assert tree.nodes["S1"].keeps_memory  # finished actions are not redone
    tree, (b1, _c, s1, _a) = edits.chain(tree, "X", [("Y", {})])
    assert not tree.nodes[b1].keeps_memory and tree.nodes[s1].keeps_memory


def test_edits_do_not_mutate_their_input():
    tree = guided()
    before = store.dumps(tree)
    edits.add_leaf(tree, "action", "A")
    edits.chain(tree, "X", [("Y", {})])
    assert store.dumps(tree) == before
