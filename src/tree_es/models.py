"""The models the search can train, behind one interface (thesis 2.0.1: trees vs continuous models).

- `tree`: the thesis's binary tree (`tree.Tree`), grown on stagnation by Algorithm 3;
- `linear`: a single linear node, never grown: the continuous model of the same family;
- `mlp`: a small tanh network, the usual continuous function approximator.

All three expose the same thing to the search: a flat weight vector, a picklable
weight-free `layout` from which workers build a batched forward pass over a population,
and (for trees) `grow`. One training loop (`search.train`) serves them all.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .compiled import BatchedTree, TreeLayout
from .tree import Tree, TreeFormatError

FORMAT = "tree-es/model"
VERSION = 1


class Batched(Protocol):
    """A model structure evaluated with P weight vectors on P inputs."""

    def forward(self, X: np.ndarray, counts: np.ndarray | None = None) -> np.ndarray: ...


class Model(Protocol):
    """What the search needs of a model."""

    kind: str

    @property
    def n_weights(self) -> int: ...
    @property
    def n_nodes(self) -> int: ...
    @property
    def depth(self) -> int: ...
    def get_weights(self) -> np.ndarray: ...
    def set_weights(self, w: np.ndarray) -> None: ...
    def layout(self) -> Any: ...
    def to_dict(self) -> dict[str, Any]: ...


# ---- trees (also the `linear` model: a one-node tree with a linear leaf) --------------------
class TreeModel:
    """A `Tree` as a model; `kind` is "tree" or "linear"."""

    def __init__(self, tree: Tree, kind: str = "tree") -> None:
        self.tree = tree
        self.kind = kind

    n_weights = property(lambda self: self.tree.n_weights)
    n_nodes = property(lambda self: self.tree.n_nodes)
    depth = property(lambda self: self.tree.depth)

    def get_weights(self) -> np.ndarray:
        """Flat weights in pre-order."""
        return self.tree.get_weights()

    def set_weights(self, w: np.ndarray) -> None:
        """Write flat weights."""
        self.tree.set_weights(w)

    def layout(self) -> TreeLayout:
        """Weight-free structure for batched evaluation."""
        return TreeLayout.of(self.tree)

    def can_grow(self, max_nodes: int) -> bool:
        """Whether two more nodes still fit under `max_nodes`."""
        return self.kind == "tree" and self.tree.n_nodes + 2 <= max_nodes

    def grow(
        self, rng: np.random.Generator, leaf_index: int | None = None, init_scale: float = 0.1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Algorithm 3 (`Tree.add_node`) at a random leaf or the given pre-order node.

        Returns, for every coordinate of the new weight vector, the old coordinate it holds or
        copies (-1 for a fresh root's weights) and a group id (0: kept, 1: copied parent,
        2: copied leaf), so a search can carry its step sizes over to the grown tree.
        """
        leaf = self.tree.node(leaf_index) if leaf_index is not None else None
        _, source, group = self.tree.grow(rng, leaf=leaf, init_scale=init_scale)
        return source, group

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"kind": self.kind, "tree": self.tree.to_dict()}

    def copy(self) -> TreeModel:
        """Deep copy."""
        return TreeModel(self.tree.copy(), self.kind)


# ---- multilayer perceptron ------------------------------------------------------------------
@dataclass(frozen=True)
class MLPLayout:
    """Sizes of a tanh MLP: inputs, hidden layers, outputs; weights per layer (n_out, n_in + 1)."""

    sizes: tuple[int, ...]

    @property
    def n_weights(self) -> int:
        """Total number of weights (biases included)."""
        return sum(o * (i + 1) for i, o in zip(self.sizes[:-1], self.sizes[1:]))


class BatchedMLP:
    """A tanh MLP with P weight vectors; linear output layer."""

    def __init__(self, layout: MLPLayout, weights: np.ndarray) -> None:
        weights = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        self.layers = []
        off = 0
        for i, o in zip(layout.sizes[:-1], layout.sizes[1:]):
            k = o * (i + 1)
            self.layers.append(weights[:, off : off + k].reshape(-1, o, i + 1))
            off += k

    def forward(self, X: np.ndarray, counts: np.ndarray | None = None) -> np.ndarray:
        """(P, n_inputs) -> (P, n_outputs); `counts` is ignored (an MLP has no nodes to visit)."""
        h = np.asarray(X, dtype=np.float64)
        last = len(self.layers) - 1
        for j, w in enumerate(self.layers):
            h = np.einsum("poi,pi->po", w[..., :-1], h) + w[..., -1]
            if j < last:
                h = np.tanh(h)
        return h


class MLPModel:
    """A tanh MLP as a model (a continuous baseline); it never grows."""

    kind = "mlp"

    def __init__(self, sizes: tuple[int, ...], weights: np.ndarray | None = None) -> None:
        self._layout = MLPLayout(tuple(int(s) for s in sizes))
        self.weights = np.zeros(self._layout.n_weights) if weights is None else np.asarray(weights, float).copy()

    n_weights = property(lambda self: self._layout.n_weights)
    n_nodes = property(lambda self: sum(self._layout.sizes[1:]))
    depth = property(lambda self: len(self._layout.sizes) - 1)

    def get_weights(self) -> np.ndarray:
        """Flat weights, layer by layer, each (n_out, n_in + 1) row-major."""
        return self.weights.copy()

    def set_weights(self, w: np.ndarray) -> None:
        """Write flat weights."""
        w = np.asarray(w, dtype=np.float64).reshape(-1)
        if w.shape[0] != self.n_weights:
            raise ValueError(f"mlp has {self.n_weights} weights, got {w.shape[0]}")
        self.weights = w.copy()

    def layout(self) -> MLPLayout:
        """Weight-free structure."""
        return self._layout

    def can_grow(self, max_nodes: int) -> bool:
        """MLPs do not grow."""
        return False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"kind": "mlp", "sizes": list(self._layout.sizes), "weights": [float(x) for x in self.weights]}

    def copy(self) -> MLPModel:
        """Deep copy."""
        return MLPModel(self._layout.sizes, self.weights)


# ---- construction and batched evaluation ----------------------------------------------------
def build_model(
    kind: str,
    n_inputs: int,
    n_outputs: int,
    rng: np.random.Generator,
    *,
    leaf: str = "linear",
    init_depth: int = 0,
    hidden: tuple[int, ...] = (16,),
    init_scale: float = 0.1,
) -> TreeModel | MLPModel:
    """The initial model of a run: a complete tree of `init_depth`, one linear node, or an MLP."""
    if kind in ("tree", "linear"):
        depth = init_depth if kind == "tree" else 0
        leaf = leaf if kind == "tree" else "linear"
        return TreeModel(Tree.complete(depth, n_inputs, n_outputs, leaf, rng, init_scale), kind)
    if kind == "mlp":
        sizes = (n_inputs, *hidden, n_outputs)
        layout = MLPLayout(sizes)
        # uniform init scaled by fan-in keeps tanh units out of saturation
        w = []
        for i, o in zip(sizes[:-1], sizes[1:]):
            w.append(rng.uniform(-1, 1, o * (i + 1)) / np.sqrt(i + 1))
        return MLPModel(sizes, np.concatenate(w) if w else np.zeros(layout.n_weights))
    raise ValueError(f"unknown model kind {kind!r}; known: tree, linear, mlp")


def batched(layout: Any, weights: np.ndarray) -> Batched:
    """A batched forward pass of `layout` with one weight vector per row of `weights`."""
    if isinstance(layout, TreeLayout):
        return BatchedTree(layout, weights)
    if isinstance(layout, MLPLayout):
        return BatchedMLP(layout, weights)
    raise TypeError(f"unknown layout {type(layout).__name__}")


def model_from_dict(data: dict[str, Any]) -> TreeModel | MLPModel:
    """Inverse of `Model.to_dict`; raises TreeFormatError for malformed input."""
    kind = data.get("kind") if isinstance(data, dict) else None
    if kind in ("tree", "linear"):
        return TreeModel(Tree.from_dict(data.get("tree")), kind)  # type: ignore[arg-type]  # from_dict checks it
    if kind == "mlp":
        try:
            sizes = tuple(int(s) for s in data["sizes"])
            weights = np.asarray(data["weights"], dtype=np.float64).reshape(-1)
            layout = MLPLayout(sizes)
            if layout.n_weights != weights.shape[0]:  # checked before the sizes allocate anything
                raise ValueError(f"mlp has {layout.n_weights} weights, got {weights.shape[0]}")
            model = MLPModel(sizes, weights)
        except (KeyError, TypeError, ValueError) as err:
            raise TreeFormatError(f"mlp: {err}") from None
        return model
    raise TreeFormatError(f"unknown model kind {kind!r}; known: tree, linear, mlp")
