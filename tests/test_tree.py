"""The binary tree: hand-built routing (Algorithm 2), growth (Algorithm 3), weights, JSON."""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tree_es.functions import FUNCTIONS, Constant, Linear
from tree_es.tree import Node, Tree, TreeFormatError, prune_unvisited


@pytest.mark.parametrize(
    "x, expected",
    [
        ([1.0, 1.0], [1.0, 0.0]),  # x0 > .5, x1 > 0: leaf A
        ([1.0, -1.0], [0.0, 1.0]),  # x0 > .5, x1 <= 0: leaf B
        ([1.0, 0.0], [0.0, 1.0]),  # x1 == 0 is not > 0: right
        ([0.5, 5.0], [0.5, 0.5]),  # x0 - .5 == 0 is not > 0: right, leaf C
        ([-3.0, 1.0], [0.5, 0.5]),
    ],
)
def test_hand_tree_routing(tree3: Tree, x: list[float], expected: list[float]) -> None:
    np.testing.assert_array_equal(tree3.activate(np.array(x)), expected)


def test_activation_counts_follow_the_path(tree3: Tree) -> None:
    tree3.activate(np.array([1.0, 1.0]))
    tree3.activate(np.array([-1.0, 1.0]))
    # pre-order: root, inner, A, B, C
    assert tree3.activation_counts() == [2, 1, 1, 0, 1]


def test_counts_and_flat_weights(tree3: Tree) -> None:
    tree3.check()
    assert tree3.n_nodes == 5 and tree3.depth == 2
    w = tree3.get_weights()
    np.testing.assert_array_equal(w, [1, 0, -0.5, 0, 1, 0, 1, 0, 0, 1, 0.5, 0.5])
    tree3.set_weights(w * 2)
    np.testing.assert_array_equal(tree3.root.left.left.fn.weights, [2.0, 0.0])
    with pytest.raises(ValueError, match="12 weights"):
        tree3.set_weights(np.zeros(3))


def test_add_node_at_root_makes_linear_root() -> None:
    rng = np.random.default_rng(0)
    t = Tree.complete(0, 3, 2, "constant", rng)
    leaf = t.root
    t.add_node(rng)
    assert t.root.fn.name == "linear" and t.root.left is leaf
    assert t.root.right.fn.name == "constant"
    np.testing.assert_array_equal(t.root.right.fn.weights, leaf.fn.weights)
    assert (t.n_nodes, t.n_weights) == (3, 4 + 2 + 2)
    t.check()


def test_add_node_copies_parent_and_keeps_side(tree3: Tree) -> None:
    leaf_b = tree3.root.left.right
    old_parent = tree3.root.left
    new_parent = tree3.add_node(np.random.default_rng(0), leaf=leaf_b)
    assert old_parent.right is new_parent and new_parent.parent is old_parent
    assert new_parent.right is leaf_b  # the leaf keeps its side
    np.testing.assert_array_equal(new_parent.fn.weights, old_parent.fn.weights)
    assert new_parent.fn is not old_parent.fn
    assert tree3.n_nodes == 7 and tree3.root.n_weights == 12 + 3 + 2
    tree3.check()


trees = st.builds(
    lambda depth, leaf, n_in, n_out, seed: (
        Tree.complete(depth, n_in, n_out, leaf, np.random.default_rng(seed), 1.0),
        seed,
    ),
    st.integers(0, 3),
    st.sampled_from(list(FUNCTIONS)),
    st.integers(1, 5),
    st.integers(1, 3),
    st.integers(0, 2**31),
)


@settings(max_examples=60, deadline=None)
@given(trees, st.integers(1, 6))
def test_growth_preserves_output_and_counts(case: tuple[Tree, int], steps: int) -> None:
    tree, seed = case
    rng = np.random.default_rng(seed)
    xs = rng.normal(size=(64, tree.n_inputs)) * 2
    before = [tree.activate(x) for x in xs]
    for _ in range(steps):
        n, w = tree.n_nodes, tree.n_weights
        tree.add_node(rng)
        tree.check()  # links and subtree counts consistent
        assert tree.n_nodes == n + 2
        assert tree.n_weights == len(tree.get_weights()) > w
        after = [tree.activate(x) for x in xs]
        for a, b in zip(before, after):
            np.testing.assert_array_equal(a, b)


@settings(max_examples=30, deadline=None)
@given(trees)
def test_json_round_trip(case: tuple[Tree, int]) -> None:
    tree, seed = case
    tree.add_node(np.random.default_rng(seed))
    back = Tree.from_dict(json.loads(json.dumps(tree.to_dict())))
    np.testing.assert_array_equal(back.get_weights(), tree.get_weights())
    xs = np.random.default_rng(seed).normal(size=(16, tree.n_inputs))
    for x in xs:
        np.testing.assert_array_equal(back.activate(x), tree.activate(x))


def test_from_dict_errors(tree3: Tree) -> None:
    d = tree3.to_dict()
    with pytest.raises(TreeFormatError, match="version 99"):
        Tree.from_dict({**d, "version": 99})
    bad = json.loads(json.dumps(d))
    bad["root"]["left"]["fn"]["weights"] = [1.0]
    with pytest.raises(TreeFormatError, match="node root:L: .*expected 3 weights"):
        Tree.from_dict(bad)
    bad = json.loads(json.dumps(d))
    del bad["root"]["right"]
    with pytest.raises(TreeFormatError, match="has one child"):
        Tree.from_dict(bad)


def test_prune_unvisited_keeps_outputs_on_visited_inputs() -> None:
    rng = np.random.default_rng(3)
    tree = Tree.complete(3, 2, 2, "linear", rng, 1.0)
    xs = rng.normal(size=(50, 2)) * np.array([1.0, 0.0])  # x1 = 0: some branches never taken
    for x in xs:
        tree.activate(x)
    counts = tree.activation_counts()
    assert counts == [50, 34, 0, 0, 0, 34, 2, 32, 16, 6, 0, 6, 10, 10, 0]
    pruned, kept = prune_unvisited(tree, counts, return_index=True)
    # split 1 never went left (2: 0 visits), 9 never left (10), 12 never right (14): each
    # is replaced by its visited child; the pre-order indices of the nodes kept, in order
    assert kept == [0, 5, 6, 7, 8, 11, 13] and pruned.n_nodes == 7 and pruned.depth == 2
    np.testing.assert_array_equal(
        pruned.get_weights(), np.concatenate([list(tree.nodes())[i].fn.weights for i in kept])
    )
    for x in xs:
        np.testing.assert_array_equal(pruned.activate(x), tree.activate(x))


# ---- defaults, random walks, messages of check and from_dict (mutation survivors, issue 16) ------
def test_complete_and_add_node_draw_weights_from_plus_minus_0_1_by_default() -> None:
    tree = Tree.complete(1, 2, 1, "constant", np.random.default_rng(0))  # pre-order: split (3), leaf, leaf
    np.testing.assert_array_equal(tree.get_weights(), np.random.default_rng(0).uniform(-0.1, 0.1, 5))
    single = Tree.complete(0, 2, 1, "constant", np.random.default_rng(0))
    single.add_node(np.random.default_rng(7))  # a single leaf: no walk, the new root draws first
    np.testing.assert_array_equal(single.root.fn.weights, np.random.default_rng(7).uniform(-0.1, 0.1, 3))
    assert single.root.fn.weights.tolist() == [0.025019093320933383, 0.07944276019391511, 0.05513713804903872]


def test_random_leaf_goes_left_below_one_half() -> None:
    tree = Tree.complete(2, 1, 1, "constant", np.random.default_rng(5), 1.0)
    leaves = tree.leaves()
    rng = np.random.default_rng(1)
    picked = [leaves.index(tree.random_leaf(rng)) for _ in range(12)]
    draws = np.random.default_rng(1).random(24).reshape(12, 2)
    assert picked == [2 * (a >= 0.5) + (b >= 0.5) for a, b in draws]  # leaves 0..3 = LL, LR, RL, RR
    assert picked == [3, 1, 0, 2, 2, 3, 1, 0, 0, 0, 2, 1]


def test_leaf_for_counts_only_when_asked(tree3: Tree) -> None:
    x = np.array([1.0, 1.0])
    assert tree3.leaf_for(x) is tree3.root.left.left
    assert tree3.activation_counts() == [0, 0, 0, 0, 0]
    assert tree3.leaf_for(x, count=True) is tree3.root.left.left
    assert tree3.activation_counts() == [1, 1, 0, 0, 0]  # the splits on the path; the leaf is not called


def test_add_node_refuses_a_split(tree3: Tree) -> None:
    with pytest.raises(ValueError, match="^add_node needs a leaf$"):
        tree3.add_node(np.random.default_rng(0), leaf=tree3.root)


def test_set_weights_flattens_its_argument(tree3: Tree) -> None:
    w = np.arange(12.0)
    tree3.set_weights(w.reshape(3, 4))
    np.testing.assert_array_equal(tree3.get_weights(), w)


def _broken(tree: Tree, how: str) -> Tree:
    root, inner = tree.root, tree.root.left
    if how == "right only":
        leaf = inner.left
        leaf.right = Node(Constant(2, 2), leaf)
    elif how == "no right":
        inner.right = None
    elif how == "parent":
        inner.left.parent = root
    elif how == "counts":
        inner.n_weights += 1
    elif how == "root parent":
        root.parent = inner
    return tree


@pytest.mark.parametrize(
    "how, message",
    [
        ("right only", "a node has a right child but no left child"),
        ("no right", "an internal node lacks a right child"),
        ("parent", "a child's parent pointer is wrong"),
        ("counts", "subtree counts are out of date"),
        ("root parent", "the root has a parent"),
    ],
)
def test_check_names_the_inconsistency(tree3: Tree, how: str, message: str) -> None:
    with pytest.raises(TreeFormatError) as err:
        _broken(tree3, how).check()
    assert str(err.value) == message


def test_from_dict_keeps_the_leaf_type(tree3: Tree) -> None:
    back = Tree.from_dict(json.loads(json.dumps(tree3.to_dict())))
    assert (back.leaf, back.n_inputs, back.n_outputs) == ("constant", 2, 2)


def _with(d: dict, path: str, fn: dict) -> dict:
    bad = json.loads(json.dumps(d))
    node = bad["root"]
    for side in path:
        node = node["left" if side == "L" else "right"]
    node["fn"] = fn
    return bad


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: [d], "not a tree-es tree (expected format 'tree-es/tree')"),
        (lambda d: {**d, "format": "other"}, "not a tree-es tree (expected format 'tree-es/tree')"),
        (lambda d: {k: v for k, v in d.items() if k != "n_inputs"}, "tree header is incomplete: 'n_inputs'"),
        (lambda d: {**d, "root": None}, "node root:: missing 'fn'"),
        (lambda d: {**d, "root": {"left": d["root"]["left"]}}, "node root:: missing 'fn'"),
        (
            lambda d: _with(d, "L", Linear(2, 2).to_dict()),  # two outputs
            "node root:L: a split must be linear with 2 inputs and 1 output",
        ),
        (
            lambda d: _with(d, "L", Constant(2, 1).to_dict()),  # one output, but not linear
            "node root:L: a split must be linear with 2 inputs and 1 output",
        ),
        (
            lambda d: _with(d, "R", Constant(3, 2).to_dict()),  # the outputs fit, the inputs do not
            "node root:R: leaf has 3 inputs/2 outputs, tree has 2/2",
        ),
    ],
)
def test_from_dict_names_what_is_wrong(tree3: Tree, change: Callable[[dict], object], message: str) -> None:
    with pytest.raises(TreeFormatError) as err:
        Tree.from_dict(change(tree3.to_dict()))  # type: ignore[arg-type]
    assert str(err.value) == message


@settings(max_examples=60, deadline=None)
@given(trees, st.integers(1, 6))
def test_growth_maps_old_weights_to_new_and_keeps_the_one_index(case: tuple[Tree, int], steps: int) -> None:
    tree, seed = case
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        old = tree.get_weights()
        root_was_leaf = tree.root.is_leaf
        _, source, group = tree.grow(rng)
        new = tree.get_weights()
        assert source.shape == group.shape == new.shape
        known = source >= 0
        np.testing.assert_array_equal(new[known], old[source[known]])  # kept and copied weights
        assert set(np.unique(group[~known]).tolist()) <= {1} and (~known).any() == root_was_leaf
        assert sorted(np.unique(source[group == 0]).tolist()) == list(range(len(old)))  # each old weight kept once
        assert [n.index for n in tree.nodes()] == list(range(tree.n_nodes))
        offsets = tree.offsets()
        for n in tree.nodes():
            np.testing.assert_array_equal(new[offsets[n.index] : offsets[n.index] + n.fn.n_weights], n.fn.weights)
            assert tree.node(n.index) is n


def test_prune_with_visits_keeps_the_kept_nodes_counts() -> None:
    from tree_es.tree import Tree, prune_with_visits

    tree = Tree.complete(2, 2, 1, "constant", np.random.default_rng(0), 1.0)
    visits = [10, 0, 0, 0, 10, 6, 4]  # the left subtree was never reached
    pruned, kept = prune_with_visits(tree, visits)
    assert pruned.n_nodes == 3 and kept == [10, 6, 4]
    with pytest.raises(ValueError, match="got 3 counts for a tree of 7 nodes"):
        prune_with_visits(tree, [1, 2, 3])


def test_reprs_name_the_kind() -> None:
    from tree_es.functions import Linear
    from tree_es.tree import Node

    assert repr(Linear(3, 2)) == "Linear(n_inputs=3, n_outputs=2)"
    leaf = Node(Linear(3, 2))
    assert repr(leaf) == "Node(leaf, linear, subtree nodes=1)"


@pytest.mark.parametrize(
    "counts, kept",
    [
        ([0, 0, 0], [0, 1, 2]),  # never reached at all: nothing is known, nothing is pruned
        ([1, 0, 1], [2]),  # one visit is a visit
        ([1, 1, 0], [1]),
        ([3, 2, 1], [0, 1, 2]),
    ],
)
def test_prune_unvisited_boundaries(counts: list[int], kept: list[int]) -> None:
    from tree_es.tree import Tree, prune_unvisited

    tree = Tree.complete(1, 2, 1, "constant", np.random.default_rng(0), 1.0)
    pruned, index = prune_unvisited(tree, counts, return_index=True)
    assert index == kept and pruned.n_nodes == len(kept) and pruned.root.parent is None
    pruned.check()


def test_split_repr() -> None:
    from tree_es.tree import Tree

    tree = Tree.complete(1, 2, 1, "constant", np.random.default_rng(0))
    assert repr(tree.root) == "Node(split, linear, subtree nodes=3)"
