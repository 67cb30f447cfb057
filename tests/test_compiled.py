"""The compiled, batched tree equals the pointer-based Algorithm 2 exactly."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tree_es.compiled import BatchedTree, TreeLayout, compile_tree
from tree_es.functions import FUNCTIONS
from tree_es.tree import Tree


def grown(depth: int, leaf: str, n_in: int, n_out: int, growths: int, seed: int) -> Tree:
    rng = np.random.default_rng(seed)
    tree = Tree.complete(depth, n_in, n_out, leaf, rng, 1.0)
    for _ in range(growths):
        tree.add_node(rng)
    # perturb so copied nodes differ and every branch can be reached
    tree.set_weights(tree.get_weights() + rng.normal(size=tree.n_weights))
    return tree


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 3),
    st.sampled_from(list(FUNCTIONS)),
    st.integers(1, 6),
    st.integers(1, 4),
    st.integers(0, 6),
    st.integers(0, 2**31),
)
def test_batched_equals_pointer_tree(depth: int, leaf: str, n_in: int, n_out: int, growths: int, seed: int) -> None:
    rng = np.random.default_rng(seed + 1)
    P = 7
    trees = []
    base = grown(depth, leaf, n_in, n_out, growths, seed)
    for _ in range(P):  # same structure, different weights
        t = base.copy()
        t.set_weights(rng.normal(size=t.n_weights))
        trees.append(t)
    layout = TreeLayout.of(base)
    W = np.stack([t.get_weights() for t in trees])
    X = rng.normal(size=(P, n_in)) * 3
    counts = np.zeros((P, layout.n_nodes), dtype=np.int64)
    out = BatchedTree(layout, W).forward(X, counts)
    for p, t in enumerate(trees):
        t.reset_counts()
        np.testing.assert_array_equal(out[p], t.activate(X[p]))  # bit-identical
        assert counts[p].tolist() == t.activation_counts()


def test_single_tree_compile(tree3: Tree) -> None:
    c = compile_tree(tree3)
    for x in ([1.0, 1.0], [1.0, -1.0], [0.0, 0.0]):
        np.testing.assert_array_equal(c.forward(np.array([x]))[0], tree3.activate(np.array(x)))


# ---- the layout's arrays, the weight check, float outputs (mutation survivors, issue 16) ---------
def test_layout_of_the_hand_tree(tree3: Tree) -> None:
    layout = TreeLayout.of(tree3)  # pre-order: root, inner, A, B, C
    assert (layout.left, layout.right) == ((1, 2, -1, -1, -1), (4, 3, -1, -1, -1))
    assert (layout.offsets, layout.n_weights, layout.depth, layout.n_nodes) == ((0, 3, 6, 8, 10), 12, 2, 5)


def test_batched_tree_checks_the_weight_count_and_computes_in_float64(tree3: Tree) -> None:
    layout = TreeLayout.of(tree3)
    with pytest.raises(ValueError, match=r"^layout needs 12 weights, got 3$"):
        BatchedTree(layout, np.zeros((2, 3)))
    ints = np.array([1, 0, 0, 0, 1, 0, 7, 8, 9, 10, 11, 12])  # integer weights, constant leaves
    out = BatchedTree(layout, ints).forward(np.array([[1.0, 1.0]]))
    assert out.dtype == np.float64 and out.tolist() == [[7.0, 8.0]]


def test_count_path_adds_one_visit_per_node_on_each_path() -> None:
    from tree_es.compiled import compile_tree
    from tree_es.tree import Tree

    tree = Tree.complete(2, 2, 1, "constant", np.random.default_rng(0), 1.0)
    c = compile_tree(tree)
    counts = np.zeros((1, 7), dtype=np.int64)
    c.count_path(np.array([3]), counts)  # leaf 3 = left, right: path 0 -> 1 -> 3
    c.count_path(np.array([6]), counts)  # leaf 6 = right, right: path 0 -> 4 -> 6
    np.testing.assert_array_equal(counts, [[2, 1, 0, 1, 1, 0, 1]])
