"""Types of the C step kernel (src/tree_es/_step.c); the arrays are numpy arrays."""

from typing import Any

def act(n: int, d: int, X: Any, tree: tuple[Any, ...]) -> None: ...
def step(
    n: int,
    d: int,
    got: Any,
    ids: Any,
    done: Any,
    trunc: Any,
    obs: Any,
    rewards: Any,
    obs64: Any,
    ret: Any,
    live: Any,
    start: Any,
    t: int,
    limit: int,
    results: tuple[Any, ...],
    moments: tuple[Any, Any] | None,
    tree: tuple[Any, ...],
    ctl: tuple[Any, Any, Any] | None,
) -> int: ...
def run(
    lanes: list[tuple[Any, ...]], ctl: tuple[Any, Any, Any] | None
) -> tuple[int, int, tuple[Any, ...] | None, list[tuple[int, int, bool]]]: ...
def book(n: int, m: int, ret: Any, rewards: Any, obs: Any) -> bool: ...
def add_moments(count: int, sum: Any, sq: Any, obs: Any) -> None: ...
def ended(n: int, got: Any, ids: Any, done: Any, trunc: Any) -> list[int] | None: ...
def compact(n: int, keep: Any, arrays: tuple[Any, ...]) -> int: ...
def np_sum(n: int, values: Any) -> float: ...
