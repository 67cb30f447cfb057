"""The tree flattened into arrays for fast, batched activation (Algorithm 2 in numpy).

`TreeLayout` describes a tree's *structure* (children, which nodes are leaves, where each
node's weights sit in the flat vector) without its weights. `BatchedTree` activates that
structure with P different weight vectors on P observations at once: CMA-ES's whole
population shares one structure, so a generation's policy cost is a fixed handful of numpy
operations per environment step instead of a Python walk per individual.

Routing does not walk the tree level by level. Every split's decision `s > 0` is computed
for every row at once; a leaf is reached exactly when all decisions on its root-to-leaf
path go its way, which one small matrix product counts (`_Structure.route`), so the cost
of routing does not grow with the depth.

The arithmetic of every node repeats `functions.Linear.forward` operation for operation
(`(w * x).sum(-1) + bias` over a contiguous last axis, so numpy sums in the same order),
so the outputs equal `Tree.activate` bit for bit (checked by the tests). This numpy form is
the reference of the compiled lockstep step (`runners.lockstep`, `_step.c`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from .functions import sigmoid
from .tree import Tree

_add_reduce = np.add.reduce


@dataclass(frozen=True)
class TreeLayout:
    """Weight-free structure of a tree, in pre-order. Picklable and cheap to send to workers."""

    n_inputs: int
    n_outputs: int
    leaf: str
    left: tuple[int, ...]  # pre-order index of the left child, -1 for leaves
    right: tuple[int, ...]
    offsets: tuple[int, ...]  # start of each node's weights in the flat vector
    n_weights: int
    depth: int

    @classmethod
    def of(cls, tree: Tree) -> TreeLayout:
        """The layout of `tree`."""
        nodes = list(tree.nodes())
        left = tuple(-1 if n.is_leaf else n.left.index for n in nodes)  # type: ignore[union-attr]
        right = tuple(-1 if n.is_leaf else n.right.index for n in nodes)  # type: ignore[union-attr]
        offsets = tuple(tree.offsets())
        return cls(tree.n_inputs, tree.n_outputs, tree.leaf, left, right, offsets, tree.n_weights, tree.depth)

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return len(self.left)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (for hashing and messages)."""
        return self.__dict__.copy()


@dataclass(frozen=True)
class _Structure:
    """Index arrays derived from a layout once (cached): where weights go, how rows route."""

    splits: np.ndarray  # pre-order indices of the splits
    leaves: np.ndarray  # pre-order indices of the leaves
    split_w: np.ndarray  # (n_splits, n_inputs) flat-weight indices of each split's coefficients
    split_b: np.ndarray  # (n_splits,) flat-weight index of each split's bias
    leaf_w: np.ndarray  # (n_leaves, n_outputs, n_inputs) coefficients (linear leaves) or
    #                     (n_leaves, n_outputs) values (constant leaves)
    leaf_b: np.ndarray  # (n_leaves, n_outputs) biases (linear leaves; empty for constant)
    route: np.ndarray  # (n_splits + 1, n_leaves): see `_structure`
    path: np.ndarray  # (n_leaves, n_nodes) int64: 1 for every node on the leaf's path
    left: np.ndarray  # (n_nodes,) int64 pre-order children, -1 at leaves (for the compiled step's walk)
    right: np.ndarray
    pos: np.ndarray  # (n_nodes,) int64: each node's index among the splits, or among the leaves


@functools.lru_cache(maxsize=128)
def _structure(layout: TreeLayout) -> _Structure:
    n, d, a = layout.n_nodes, layout.n_inputs, layout.n_outputs
    left, right = layout.left, layout.right
    offsets = np.asarray(layout.offsets)
    splits = np.array([i for i in range(n) if left[i] >= 0], dtype=np.intp)
    leaves = np.array([i for i in range(n) if left[i] < 0], dtype=np.intp)
    split_pos = {int(j): p for p, j in enumerate(splits)}
    split_w = offsets[splits][:, None] + np.arange(d)  # a split is Linear(d, 1): d coefficients, bias last
    split_b = offsets[splits] + d
    if layout.leaf == "constant":
        leaf_w = offsets[leaves][:, None] + np.arange(a)
        leaf_b = np.zeros((leaves.size, 0), dtype=np.intp)
    else:  # Linear(d, a), row-major (a, d + 1), bias last in each row
        rows = offsets[leaves][:, None] + np.arange(a) * (d + 1)
        leaf_w = rows[:, :, None] + np.arange(d)
        leaf_b = rows + d
    # A row reaches leaf k iff every split on k's path decides k's way. With D[j] = 1.0 if
    # split j's output is > 0 (go left) else 0.0, and D[n_splits] = 1.0 always,
    # (D @ route)[k] = (#left turns of k's path taken) - (#right turns of k's path where
    # the split said left) - (#left turns of k's path), which is 0 for the reached leaf
    # and negative for every other leaf: argmax picks the reached leaf. Small integers, exact.
    route = np.zeros((splits.size + 1, leaves.size))
    path = np.zeros((leaves.size, n), dtype=np.int64)
    parent = {c: i for i in range(n) if left[i] >= 0 for c in (left[i], right[i])}
    for k, node in enumerate(leaves):
        path[k, node] = 1
        child = int(node)
        while child in parent:
            p = parent[child]
            path[k, p] = 1
            if left[p] == child:
                route[split_pos[p], k] = 1.0
                route[-1, k] -= 1.0
            else:
                route[split_pos[p], k] = -1.0
            child = p
    pos = np.zeros(n, dtype=np.int64)
    pos[splits], pos[leaves] = np.arange(splits.size), np.arange(leaves.size)
    left_a, right_a = np.asarray(left, dtype=np.int64), np.asarray(right, dtype=np.int64)
    for arr in (splits, leaves, split_w, split_b, leaf_w, leaf_b, route, path, left_a, right_a, pos):
        arr.setflags(write=False)
    return _Structure(splits, leaves, split_w, split_b, leaf_w, leaf_b, route, path, left_a, right_a, pos)


class BatchedTree:
    """One tree structure with P weight vectors: `forward(X)` maps (P, n_inputs) to (P, n_outputs).

    The compiled step (`runners.lockstep`) reads the structure (`left`, `right`, `pos`, the
    sizes) and the row arrays by these names."""

    def __init__(self, layout: TreeLayout, weights: np.ndarray) -> None:
        weights = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        if weights.shape[1] != layout.n_weights:
            raise ValueError(f"layout needs {layout.n_weights} weights, got {weights.shape[1]}")
        self.layout = layout
        self.P = weights.shape[0]
        st = _structure(layout)
        self._st = st
        self.splits, self.leaves = st.splits, st.leaves
        self.left, self.right, self.pos = st.left, st.right, st.pos
        self.n_outputs, self.n_splits, self.n_leaves = layout.n_outputs, st.splits.size, st.leaves.size
        self.linear = layout.leaf != "constant"  # leaves with coefficients and biases (linear, perceptron)
        # gathered once per population: contiguous per-row blocks of coefficients and biases
        # (C-contiguous, as the compiled step needs; numpy's sums over the last axis are the same)
        self.split_w = np.ascontiguousarray(weights[:, st.split_w])  # (P, n_splits, d)
        self.split_b = np.ascontiguousarray(weights[:, st.split_b])  # (P, n_splits)
        self.leaf_w = np.ascontiguousarray(weights[:, st.leaf_w])  # (P, n_leaves, a, d) or (P, n_leaves, a)
        self.leaf_b = np.ascontiguousarray(weights[:, st.leaf_b])  # (P, n_leaves, a) or empty
        self._numpy = False  # numpy's buffers (`_numpy_buffers`) are made on first use

    def _numpy_buffers(self) -> None:
        n_leaves = self.leaves.size
        # each row's leaves as one flat axis: row r's leaf k is entry r * n_leaves + k, so the
        # reached leaves are one `take` (cheaper than indexing two axes)
        self._first = np.arange(self.P) * n_leaves
        self._flat_w = self.leaf_w.reshape(self.P * n_leaves, *self.leaf_w.shape[2:])
        self._flat_b = self.leaf_b.reshape(self.P * n_leaves, *self.leaf_b.shape[2:])
        # decision buffer: one column per split plus the constant 1.0 column of `route`
        self._decisions = np.ones((self.P, self.splits.size + 1))
        self._split_decisions = self._decisions[:, :-1]
        self._numpy = True

    @property
    def row_arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays with a row per weight vector (first axis), which a lockstep compacts in place
        as its rows end (`runners.lockstep.keep_rows`), then `trim`s."""
        return self.split_w, self.split_b, self.leaf_w, self.leaf_b

    def trim(self, m: int) -> BatchedTree:
        """Keep the first m weight vectors (the rows that go on, moved there by the lockstep)."""
        self.split_w, self.split_b, self.leaf_w, self.leaf_b = (a[:m] for a in self.row_arrays)
        self.P = m
        self._numpy = False
        return self

    def leaf_positions(self, X: np.ndarray) -> np.ndarray:
        """Index among the leaves (left to right = pre-order) of the leaf each row of X reaches."""
        return self._positions(np.asarray(X, dtype=np.float64)[:, None, :])

    def _positions(self, Xb: np.ndarray) -> np.ndarray:
        if not self.splits.size:
            return np.zeros(self.P, dtype=np.intp)
        if not self._numpy:
            self._numpy_buffers()
        # (w * x).sum(-1) + bias, the order of operations of Linear.forward; np.add.reduce is
        # what ndarray.sum calls, minus its Python wrapper
        s = _add_reduce(self.split_w * Xb, -1)
        s += self.split_b
        np.greater(s, 0.0, out=self._split_decisions)  # NaN > 0 is False: right, as in Tree.leaf_for
        return (self._decisions @ self._st.route).argmax(1)

    def route(self, X: np.ndarray) -> np.ndarray:
        """Pre-order index of the leaf each row of X reaches (Algorithm 2, all rows at once)."""
        return self.leaves[self.leaf_positions(np.asarray(X, dtype=np.float64))]

    def forward(self, X: np.ndarray, counts: np.ndarray | None = None) -> np.ndarray:
        """Leaf outputs for every row: (P, n_inputs) -> (P, n_outputs); adds path visits to `counts`."""
        Xb = np.asarray(X, dtype=np.float64)[:, None, :]
        pos = self._positions(Xb)
        if not self._numpy:
            self._numpy_buffers()
        if counts is not None:
            counts += self._st.path[pos]
        at = self._first + pos
        if self.layout.leaf == "constant":
            return self._flat_w.take(at, axis=0)  # a copy
        out = _add_reduce(self._flat_w.take(at, axis=0) * Xb, -1)
        out += self._flat_b.take(at, axis=0)
        if self.layout.leaf == "perceptron":
            out = sigmoid(out)
        return out

    def count_path(self, leaf: np.ndarray, counts: np.ndarray) -> None:
        """Add one visit to every node on each row's root-to-leaf path (`leaf`: pre-order indices)."""
        pos = np.searchsorted(self.leaves, leaf)
        counts += self._st.path[pos]


def compile_tree(tree: Tree) -> BatchedTree:
    """A batch of one: the compiled form of a single tree."""
    return BatchedTree(TreeLayout.of(tree), tree.get_weights()[None, :])
