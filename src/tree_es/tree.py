"""The binary tree model (thesis 2.3.1, 2.3.3; Algorithm 2 `activate`, Algorithm 3 `add_node`).

A node holds a pointer to its parent, a node function, its weight count and pointers to its
left and right child. Internal nodes hold a one-output `linear` split; leaves hold the
function of the chosen leaf type (constant, linear or perceptron). Every node also keeps the
number of nodes and weights of its subtree, which `add_node` propagates up to the root.

The optimizer sees one flat weight vector. Its order is the **pre-order** of the nodes
(a node, then its left subtree, then its right subtree), each node contributing its
function's weights in their own flat order (for linear functions row-major
(n_outputs, n_inputs + 1) with the bias last). Each node knows its pre-order position
(`Node.index`), kept current by every change of the tree's shape; that position is the one
index by which the compiled layout, visit counts, exports, readouts and growth's weight map
refer to a node, and `Tree.offsets` gives where its weights start.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from .functions import Linear, NodeFunction, function_from_dict, make_function

FORMAT = "tree-es/tree"
VERSION = 1


class TreeFormatError(ValueError):
    """A serialised tree is malformed; the message says what and where."""


class Node:
    """One node: parent, function, weight count, left and right child, subtree counts."""

    __slots__ = ("parent", "fn", "left", "right", "n_nodes", "n_weights", "index")

    def __init__(self, fn: NodeFunction, parent: Node | None = None) -> None:
        self.fn = fn
        self.parent = parent
        self.left: Node | None = None
        self.right: Node | None = None
        self.n_nodes = 1  # nodes in the subtree rooted here
        self.n_weights = fn.n_weights  # weights in the subtree rooted here
        self.index = -1  # pre-order position in its tree (Tree.renumber)

    @property
    def is_leaf(self) -> bool:
        """A leaf has no children (internal nodes always have two)."""
        return self.left is None

    @property
    def weight_count(self) -> int:
        """Weights of this node's own function."""
        return self.fn.n_weights

    def __repr__(self) -> str:
        kind = "leaf" if self.is_leaf else "split"
        return f"Node({kind}, {self.fn.name}, subtree nodes={self.n_nodes})"


class Tree:
    """A binary tree policy: `activate` maps an input vector to the output of one leaf."""

    def __init__(self, root: Node, n_inputs: int, n_outputs: int, leaf: str) -> None:
        self.root = root
        self.n_inputs = n_inputs
        self.n_outputs = n_outputs
        self.leaf = leaf
        self.renumber()

    def renumber(self) -> None:
        """Give every node its pre-order position (`Node.index`)."""
        for i, node in enumerate(self.nodes()):
            node.index = i

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def complete(
        cls,
        depth: int,
        n_inputs: int,
        n_outputs: int,
        leaf: str,
        rng: np.random.Generator,
        init_scale: float = 0.1,
    ) -> Tree:
        """A complete tree of `depth` (0 = one leaf): linear splits, leaves of type `leaf`,
        weights drawn uniformly from [-init_scale, init_scale] in pre-order."""

        def build(d: int, parent: Node | None) -> Node:
            if d == 0:
                fn = make_function(leaf, n_inputs, n_outputs)
            else:
                fn = Linear(n_inputs, 1)
            fn.weights = rng.uniform(-init_scale, init_scale, fn.n_weights)
            node = Node(fn, parent)
            if d > 0:
                node.left = build(d - 1, node)
                node.right = build(d - 1, node)
                node.n_nodes = 1 + node.left.n_nodes + node.right.n_nodes
                node.n_weights = fn.n_weights + node.left.n_weights + node.right.n_weights
            return node

        make_function(leaf, n_inputs, n_outputs)  # validates the leaf name early
        return cls(build(depth, None), n_inputs, n_outputs, leaf)

    # ---- Algorithm 2 --------------------------------------------------------------------
    def activate(self, x: np.ndarray) -> np.ndarray:
        """Algorithm 2: from the root, return a leaf's output; at a split go left if its
        output is > 0, else right. Counts the activation of every node on the path."""
        return self.leaf_for(x, count=True).fn(x)

    def leaf_for(self, x: np.ndarray, count: bool = False) -> Node:
        """The leaf that `activate` would use for `x` (counting split activations if asked)."""
        x = np.asarray(x, dtype=np.float64)
        node = self.root
        while not node.is_leaf:
            out = node.fn(x) if count else node.fn.forward(x)
            node = node.left if out[0] > 0 else node.right  # type: ignore[assignment]
        return node

    # ---- Algorithm 3 --------------------------------------------------------------------
    def random_leaf(self, rng: np.random.Generator) -> Node:
        """A leaf reached by a random walk from the root (left or right with probability 1/2)."""
        node = self.root
        while not node.is_leaf:
            node = node.left if rng.random() < 0.5 else node.right  # type: ignore[assignment]
        return node

    def add_node(self, rng: np.random.Generator, leaf: Node | None = None, init_scale: float = 0.1) -> Node:
        """Algorithm 3: grow the tree by two nodes above a leaf; returns the new parent.

        The leaf (picked by a random walk unless given) gets a new parent: a fresh linear
        root when the leaf is the root, otherwise a copy of the leaf's parent. A copy of the
        leaf becomes its sibling; the leaf keeps its side. Because the new parent repeats
        the old parent's split (or both children are equal), every input reaches a leaf
        with the same function as before: the tree's output is unchanged.
        """
        return self.grow(rng, leaf, init_scale)[0]

    def grow(
        self, rng: np.random.Generator, leaf: Node | None = None, init_scale: float = 0.1
    ) -> tuple[Node, np.ndarray, np.ndarray]:
        """`add_node`, with the map from the old weight vector to the new one: for every new
        coordinate the old coordinate it holds or copies (-1 for a fresh root's weights), and a
        group (0: kept, 1: the copied parent, 2: the copied leaf)."""
        if leaf is None:
            leaf = self.random_leaf(rng)
        offsets = self.offsets()  # by the old positions, which the nodes keep until renumbered
        old_parent = leaf.parent
        new_parent = self._insert(rng, leaf, init_scale)
        sibling = new_parent.right if new_parent.left is leaf else new_parent.left
        source: list[int] = []
        group: list[int] = []
        for node in self.nodes():
            if node is new_parent:
                origin, g = old_parent, 1
            elif node is sibling:
                origin, g = leaf, 2
            else:
                origin, g = node, 0
            k = node.fn.n_weights
            start = offsets[origin.index] if origin is not None else -1
            source.extend(range(start, start + k) if origin is not None else [-1] * k)
            group.extend([g] * k)
        self.renumber()
        return new_parent, np.asarray(source), np.asarray(group)

    def _insert(self, rng: np.random.Generator, leaf: Node, init_scale: float) -> Node:
        """Algorithm 3's links and counts: the new parent above `leaf` and its sibling."""
        if not leaf.is_leaf:
            raise ValueError("add_node needs a leaf")
        old_parent = leaf.parent
        if old_parent is None:
            fn = Linear(self.n_inputs, 1)
            fn.weights = rng.uniform(-init_scale, init_scale, fn.n_weights)
            new_parent = Node(fn)
            leaf_is_left = True
        else:
            new_parent = Node(old_parent.fn.copy(), old_parent)
            leaf_is_left = old_parent.left is leaf
            if leaf_is_left:
                old_parent.left = new_parent
            else:
                old_parent.right = new_parent
        sibling = Node(leaf.fn.copy(), new_parent)
        leaf.parent = new_parent
        if leaf_is_left:
            new_parent.left, new_parent.right = leaf, sibling
        else:
            new_parent.left, new_parent.right = sibling, leaf
        new_parent.n_nodes = 1 + leaf.n_nodes + sibling.n_nodes
        new_parent.n_weights = new_parent.fn.n_weights + leaf.n_weights + sibling.n_weights
        if old_parent is None:
            self.root = new_parent
        added_nodes = 2
        added_weights = new_parent.fn.n_weights + sibling.fn.n_weights
        node = old_parent
        while node is not None:  # propagate the counts up to the root
            node.n_nodes += added_nodes
            node.n_weights += added_weights
            node = node.parent
        return new_parent

    # ---- traversal and sizes ------------------------------------------------------------
    def nodes(self) -> Iterator[Node]:
        """All nodes in pre-order (the order of the flat weight vector)."""
        stack = [self.root]
        while stack:
            node = stack.pop()
            yield node
            if not node.is_leaf:
                stack.append(node.right)  # type: ignore[arg-type]
                stack.append(node.left)  # type: ignore[arg-type]

    def node(self, index: int) -> Node:
        """The node at pre-order position `index`."""
        for node in self.nodes():
            if node.index == index:
                return node
        raise IndexError(f"the tree has {self.n_nodes} nodes, no node {index}")

    def offsets(self) -> list[int]:
        """Where each node's weights start in the flat vector, by pre-order position."""
        out, off = [], 0
        for node in self.nodes():
            out.append(off)
            off += node.fn.n_weights
        return out

    def leaves(self) -> list[Node]:
        """The leaves, left to right."""
        return [n for n in self.nodes() if n.is_leaf]

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return self.root.n_nodes

    @property
    def n_weights(self) -> int:
        """Length of the flat weight vector."""
        return self.root.n_weights

    @property
    def depth(self) -> int:
        """Length of the longest root-to-leaf path (0 for a single leaf)."""

        def d(node: Node) -> int:
            return 0 if node.is_leaf else 1 + max(d(node.left), d(node.right))  # type: ignore[arg-type]

        return d(self.root)

    def check(self) -> None:
        """Assert that links and subtree counts are consistent (used by tests and loading)."""

        def visit(node: Node) -> tuple[int, int]:
            if node.is_leaf:
                if node.right is not None:
                    raise TreeFormatError("a node has a right child but no left child")
                nodes, weights = 1, node.fn.n_weights
            else:
                if node.right is None:
                    raise TreeFormatError("an internal node lacks a right child")
                for child in (node.left, node.right):
                    if child.parent is not node:  # type: ignore[union-attr]
                        raise TreeFormatError("a child's parent pointer is wrong")
                ln, lw = visit(node.left)  # type: ignore[arg-type]
                rn, rw = visit(node.right)
                nodes, weights = 1 + ln + rn, node.fn.n_weights + lw + rw
            if (node.n_nodes, node.n_weights) != (nodes, weights):
                raise TreeFormatError("subtree counts are out of date")
            return nodes, weights

        if self.root.parent is not None:
            raise TreeFormatError("the root has a parent")
        visit(self.root)

    # ---- the flat weight vector ---------------------------------------------------------
    def get_weights(self) -> np.ndarray:
        """All weights as one vector, nodes in pre-order."""
        return np.concatenate([n.fn.weights for n in self.nodes()])

    def set_weights(self, weights: np.ndarray) -> None:
        """Write a flat vector (pre-order) into the nodes."""
        weights = np.asarray(weights, dtype=np.float64).reshape(-1)
        if weights.shape[0] != self.n_weights:
            raise ValueError(f"tree has {self.n_weights} weights, got a vector of {weights.shape[0]}")
        offset = 0
        for node in self.nodes():
            k = node.fn.n_weights
            node.fn.weights = weights[offset : offset + k]
            offset += k

    def activation_counts(self) -> list[int]:
        """Activation count of every node, in pre-order."""
        return [n.fn.activations for n in self.nodes()]

    def reset_counts(self) -> None:
        """Set every node's activation count to zero."""
        for node in self.nodes():
            node.fn.activations = 0

    def copy(self) -> Tree:
        """A deep copy (fresh activation counts)."""
        return Tree.from_dict(self.to_dict())

    # ---- serialisation ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A versioned, JSON-ready description; nodes nested as {fn, left, right}."""

        def enc(node: Node) -> dict[str, Any]:
            out: dict[str, Any] = {"fn": node.fn.to_dict()}
            if not node.is_leaf:
                out["left"] = enc(node.left)  # type: ignore[arg-type]
                out["right"] = enc(node.right)  # type: ignore[arg-type]
            return out

        return {
            "format": FORMAT,
            "version": VERSION,
            "n_inputs": self.n_inputs,
            "n_outputs": self.n_outputs,
            "leaf": self.leaf,
            "root": enc(self.root),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Tree:
        """Inverse of `to_dict`; raises TreeFormatError naming the problem."""
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise TreeFormatError(f"not a tree-es tree (expected format {FORMAT!r})")
        if data.get("version") != VERSION:
            raise TreeFormatError(
                f"tree format version {data.get('version')!r} is not supported (this tree-es reads version {VERSION})"
            )
        try:
            n_in, n_out, leaf = int(data["n_inputs"]), int(data["n_outputs"]), str(data["leaf"])
        except (KeyError, TypeError, ValueError) as err:
            raise TreeFormatError(f"tree header is incomplete: {err}") from None

        def dec(d: Any, parent: Node | None, path: str) -> Node:
            if not isinstance(d, dict) or "fn" not in d:
                raise TreeFormatError(f"node {path}: missing 'fn'")
            try:
                fn = function_from_dict(d["fn"])
            except (KeyError, TypeError, ValueError) as err:
                raise TreeFormatError(f"node {path}: {err}") from None
            node = Node(fn, parent)
            has_l, has_r = "left" in d, "right" in d
            if has_l != has_r:
                raise TreeFormatError(f"node {path}: has one child; internal nodes need two")
            if has_l:
                if fn.name != "linear" or fn.n_outputs != 1 or fn.n_inputs != n_in:
                    raise TreeFormatError(f"node {path}: a split must be linear with {n_in} inputs and 1 output")
                node.left = dec(d["left"], node, path + "L")
                node.right = dec(d["right"], node, path + "R")
                node.n_nodes = 1 + node.left.n_nodes + node.right.n_nodes
                node.n_weights = fn.n_weights + node.left.n_weights + node.right.n_weights
            elif fn.n_inputs != n_in or fn.n_outputs != n_out:
                raise TreeFormatError(
                    f"node {path}: leaf has {fn.n_inputs} inputs/{fn.n_outputs} outputs, tree has {n_in}/{n_out}"
                )
            return node

        tree = cls(dec(data.get("root"), None, "root:"), n_in, n_out, leaf)
        tree.check()
        return tree


def prune_unvisited(tree: Tree, counts: list[int], return_index: bool = False) -> Any:
    """A copy of `tree` without the subtrees whose activation count is zero.

    `counts` are per-node activation counts in pre-order (e.g. from the test episodes).
    A split one of whose children was never reached always routed the other way on those
    inputs, so it is replaced by its reached child: on the counted inputs the pruned tree
    returns exactly the same outputs. With `return_index`, also returns the pre-order
    indices (in `tree`) of the nodes kept, in the pruned tree's pre-order.
    """
    nodes = list(tree.nodes())
    if len(counts) != len(nodes):
        raise ValueError(f"got {len(counts)} counts for a tree of {len(nodes)} nodes")
    pruned = tree.copy()  # the same pre-order: each copy's index is its original's

    def simplify(node: Node) -> Node:
        while not node.is_leaf:
            left, right = node.left, node.right
            if counts[left.index] == 0 and counts[right.index] > 0:  # type: ignore[union-attr]
                child = right
            elif counts[right.index] == 0 and counts[left.index] > 0:  # type: ignore[union-attr]
                child = left
            else:
                break
            child.parent = node.parent  # type: ignore[union-attr]
            node = child  # type: ignore[assignment]
        if not node.is_leaf:
            node.left = simplify(node.left)  # type: ignore[arg-type]
            node.right = simplify(node.right)  # type: ignore[arg-type]
            node.left.parent = node
            node.right.parent = node
        node.n_nodes = 1 if node.is_leaf else 1 + node.left.n_nodes + node.right.n_nodes  # type: ignore[union-attr]
        node.n_weights = node.fn.n_weights + (0 if node.is_leaf else node.left.n_weights + node.right.n_weights)  # type: ignore[union-attr]
        return node

    root = simplify(pruned.root)
    root.parent = None
    pruned.root = root
    pruned.check()
    kept = [n.index for n in pruned.nodes()]  # the original positions, before renumbering
    pruned.renumber()
    if return_index:
        return pruned, kept
    return pruned


def prune_with_visits(tree: Tree, visits: list[int]) -> tuple[Tree, list[int]]:
    """`prune_unvisited` and the visit counts of the nodes kept (pre-order of the pruned tree)."""
    pruned, kept = prune_unvisited(tree, visits, return_index=True)
    return pruned, [visits[i] for i in kept]
