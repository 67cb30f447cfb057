"""Types of the compiled lockstep step (src/tree_es/_step.c); the arrays are numpy arrays."""

from typing import Any

class Population:
    """A lockstep population's arrays (its tree, live rows and results), held for its steps."""

    def __init__(self, loop: Any) -> None: ...
    def act(self, obs: Any, inputs: Any, acts: Any) -> None: ...
    def book(self, t: int, obs: Any, rewards: Any, ended: Any, keep: Any) -> int: ...
