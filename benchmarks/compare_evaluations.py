"""Every field of a broad set of evaluations, pickled, and compared byte for byte with another run.

A change to the lockstep step (the runners, the compiled tree, the step kernel) must leave
every result as it was. This runs `fitness.Evaluator.episodes` over 8 environments, constant,
linear and perceptron leaves at depths 0, 1 and 3 and a grown tree, an MLP, both backends
(envpool where it has the env), 1 and 2 workers, observation scaling none, bounds and running
(raw observations with their sums collected, as the search runs it), node visits on and off,
the walkers' shaping (watched and training), and a step budget that aborts; with fixed random
weights and seeds. Each case's returns, lengths, non-finite flags, visits, observation sums,
distances and falls (or the abort) are pickled.

    python benchmarks/compare_evaluations.py --out before.pkl          # on the old code
    python benchmarks/compare_evaluations.py --against before.pkl      # on the new: "N cases, 0 differences"
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
import zlib
from collections.abc import Iterator
from typing import Any

import numpy as np

from tree_es.compiled import TreeLayout
from tree_es.fitness import Aborted, Evaluator, episode_seeds
from tree_es.models import MLPLayout
from tree_es.runners import Shaping
from tree_es.tree import Tree

#: (gymnasium id, env_kwargs, nsteps): a step limit below the env's own on some, so that
#: the limit path runs
ENVS: list[tuple[str, dict, int]] = [
    ("CartPole-v1", {}, 0),
    ("Acrobot-v1", {}, 120),
    ("MountainCar-v0", {}, 0),
    ("LunarLander-v3", {}, 0),
    ("Pendulum-v1", {}, 0),
    ("MountainCarContinuous-v0", {}, 300),
    ("BipedalWalker-v3", {}, 250),
    ("LunarLanderContinuous-v3", {}, 400),
]
LEAVES = ("constant", "linear", "perceptron")
DEPTHS = (0, 1, 3)
FIELDS = ("returns", "lengths", "nonfinite", "counts", "obs_sum", "obs_sq", "distance", "fell")


def _models(n_in: int, n_out: int, rng: np.random.Generator, small: bool) -> Iterator[tuple[str, Any, int]]:
    """(name, layout, number of weights): trees of every leaf and depth, a grown tree, an MLP."""
    kinds = [("linear", 3), ("constant", 1)] if small else [(leaf, depth) for leaf in LEAVES for depth in DEPTHS]
    for leaf, depth in kinds:
        tree = Tree.complete(depth, n_in, n_out, leaf, rng)
        yield f"{leaf}-d{depth}", TreeLayout.of(tree), tree.n_weights
    tree = Tree.complete(1, n_in, n_out, "linear" if small else "perceptron", rng)
    tree.grow(rng)
    tree.grow(rng)
    yield f"grown-{tree.leaf}", TreeLayout.of(tree), tree.n_weights
    mlp = MLPLayout((n_in, 8, n_out))
    yield "mlp", mlp, mlp.n_weights


def _fields(ep: Any) -> dict[str, Any]:
    return {name: getattr(ep, name) for name in FIELDS}


def _cases_of(ev: Evaluator, env: str, tag: str, scalings: tuple[str, ...], small: bool) -> Iterator[tuple[str, Any]]:
    """The cases of one evaluator: (name, result fields or the abort's reason)."""
    adapter = ev.adapter("linear")
    rng = np.random.default_rng(zlib.crc32(f"{env}/{tag}".encode()))
    P, E = (12, 2) if small else (6, 2)
    seeds = episode_seeds(7, "train", len(tag), E)
    for i, (name, layout, n_w) in enumerate(_models(adapter.n_inputs, adapter.n_outputs, rng, small)):
        weights = rng.normal(0.0, 1.0 if i % 2 else 0.3, (P, n_w))
        for scaling in scalings:
            count = isinstance(layout, TreeLayout) and (i + len(scaling)) % 3 != 0
            ep = ev.episodes(layout, weights, seeds, count=count, collect=scaling == "running")
            yield f"{env}/{tag}/{name}/{scaling}/count={count}", _fields(ep)
    if env.startswith("BipedalWalker"):
        tree = Tree.complete(1, adapter.n_inputs, adapter.n_outputs, "linear", rng)
        layout, weights = TreeLayout.of(tree), rng.normal(0.0, 0.5, (P, tree.n_weights))
        for sname, sh in (("watched", Shaping(2, -100.0)), ("trained", Shaping(2, -100.0, -10.0, 40, 0.5))):
            ep = ev.episodes(layout, weights, seeds, count=True, collect=True, shaping=sh)
            yield f"{env}/{tag}/shaping-{sname}", _fields(ep)
    tree = Tree.complete(3, adapter.n_inputs, adapter.n_outputs, "linear", rng)
    try:
        ev.episodes(TreeLayout.of(tree), rng.normal(0.0, 1.0, (P, tree.n_weights)), seeds, count=True, step_limit=60)
        yield f"{env}/{tag}/budget", "not aborted"
    except Aborted as err:
        yield f"{env}/{tag}/budget", f"aborted {err.reason}"


def cases(quick: bool = False) -> Iterator[tuple[str, Any]]:
    """Every case in a fixed order."""
    try:
        import envpool  # noqa: F401

        backends = ("gymnasium", "envpool")
    except ImportError:
        backends = ("gymnasium",)
        print("envpool is not installed: gymnasium only", file=sys.stderr)
    for env, kwargs, nsteps in ENVS[:2] if quick else ENVS:
        for backend in backends:
            for workers in (1, 2):
                for runner_scaling in ("none", "bounds"):
                    scalings = ("none", "running") if runner_scaling == "none" else ("bounds",)
                    tag = f"{backend}/w{workers}"
                    with Evaluator(env, kwargs, nsteps, backend, workers, runner_scaling) as ev:
                        yield from _cases_of(ev, env, f"{tag}/{runner_scaling}", scalings, small=workers > 1)


def differences(a: Any, b: Any) -> list[str]:
    """What differs between two cases' results (dtype, shape or bytes of a field)."""
    if isinstance(a, str) or isinstance(b, str):
        return [] if a == b else [f"{a!r} vs {b!r}"]
    out = []
    for name in FIELDS:
        x, y = a[name], b[name]
        if x is None or y is None:
            if (x is None) != (y is None):
                out.append(f"{name}: present in one only")
            continue
        if x.dtype != y.dtype or x.shape != y.shape or x.tobytes() != y.tobytes():
            out.append(f"{name}: differs")
    return out


def main(argv: list[str] | None = None) -> int:
    """Run every case; write them (--out) and/or compare them with a pickle (--against)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="pickle the results here")
    ap.add_argument("--against", help="compare with this pickle of an earlier run")
    ap.add_argument("--quick", action="store_true", help="two envs only (checks that it runs)")
    args = ap.parse_args(argv)
    start = time.perf_counter()
    results = dict(cases(args.quick))
    print(f"{len(results)} cases in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    if args.out:
        with open(args.out, "wb") as f:
            pickle.dump(results, f)
    if not args.against:
        return 0
    with open(args.against, "rb") as f:
        before = pickle.load(f)
    diff = 0
    for name in sorted(set(before) | set(results)):
        if name not in before or name not in results:
            print(f"{name}: in one run only")
            diff += 1
            continue
        found = differences(before[name], results[name])
        if found:
            print(f"{name}: {'; '.join(found)}")
            diff += 1
    print(f"{len(results)} cases, {diff} differences")
    return 1 if diff else 0


if __name__ == "__main__":
    raise SystemExit(main())
