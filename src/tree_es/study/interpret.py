"""Trees that are read (thesis 2.3.3 and 2.0.1: interpretability is the reason for trees).

Under argmax, linear and MLP policies on a `Discrete` action space are piecewise constant
too, so "a tree is a piecewise policy" does not by itself separate the model classes. What
can differ is measured here on the test episodes of a run:

- which leaves are used and each leaf's share of the visits (a tree whose second leaf gets
  1 of 23,176 visits acts as one linear policy);
- action switches per episode (for every model class), leaf switches, and the number of
  distinct leaves, actions and (leaf, action) regions an episode visits;
- what each leaf does: its action distribution (Discrete) or mean action (Box), split by
  phase of the episode where the task has phases (Pendulum: swing-up vs balancing near
  upright, with the share of steps whose torque is along the angular velocity, i.e. pumps
  energy into the swing; LunarLander: descent vs legs on the ground);
- the full rules of a tree without cut-offs: one row per leaf with its path conditions and
  its function over the named features.

Episodes are replayed step by step with the Gymnasium env and the run's test seeds (the
seeds of `eval.csv`, which are `tree_es.fitness.episode_seeds(seed, "test", 0, n)`).
Leaves are numbered by their pre-order index in the saved model, as in `tree.json`'s
`visits` and `tree-es show --stats`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from tree_es.export import equation, leaf_text
from tree_es.fitness import episode_seeds
from tree_es.modelfile import Agent, load_model
from tree_es.policy import env_family
from tree_es.records import read_run_record
from tree_es.tree import Node, Tree, prune_unvisited

from .replay import replay

BALANCE_ANGLE = math.pi / 4
"""Pendulum: |angle from upright| at most this (45 degrees) is the balancing phase."""

EPISODE_COLUMNS = [
    "episode",
    "seed",
    "length",
    "return",
    "action_switches",
    "leaf_switches",
    "leaves_visited",
    "actions_used",
    "regions_visited",
]
RULE_COLUMNS = ["leaf", "depth", "conditions", "rule", "visits", "share"]


# ---- replaying test episodes ---------------------------------------------------------------------
def trace_episodes(
    model: Any, meta: dict[str, Any], seeds: Iterable[int], max_steps: int | None = None
) -> pd.DataFrame:
    """Every step of the episodes with these seeds: episode, seed, step, leaf, action, reward, obs.

    `leaf` is the pre-order index of the leaf that chose the action (-1 for an MLP); the
    action is the int of a Discrete env (column `action`) or the clipped vector of a Box
    env (columns `act_<name>`); observations are the raw ones the policy saw (`obs_<name>`).
    The frame's attrs hold env, kind, discrete, feature_names and action_names.
    """
    agent = Agent(model, meta)
    adapter = agent.adapter
    tree: Tree | None = getattr(model, "tree", None)
    features, actions = adapter.feature_names, adapter.action_names
    rows: list[list[float]] = []
    for episode, seed in enumerate(seeds):
        for step in replay(agent, int(seed), tree=tree, inputs=adapter.inputs, max_steps=max_steps):
            if step.final:
                break
            act = step.action
            a = [float(act)] if adapter.discrete else [float(v) for v in np.atleast_1d(act)]
            rows.append([episode, int(seed), step.t, step.leaf, *a, step.reward, *map(float, step.obs)])
    act_cols = ["action"] if adapter.discrete else [f"act_{a}" for a in actions]
    columns = ["episode", "seed", "step", "leaf", *act_cols, "reward", *[f"obs_{f}" for f in features]]
    frame = pd.DataFrame(rows, columns=columns)
    frame = frame.astype({"episode": int, "seed": np.int64, "step": int, "leaf": int})
    if adapter.discrete:
        frame["action"] = frame["action"].astype(int)
    frame.attrs.update(
        env=agent.env_id,
        kind=getattr(model, "kind", "tree"),
        discrete=adapter.discrete,
        feature_names=features,
        action_names=actions,
    )
    return frame


def eval_seeds(run: str | Path, n: int | None = None) -> list[int]:
    """The first `n` (all if None) test-episode seeds of a run: eval.csv's, else from run.json's seed."""
    run = Path(run)
    if (run / "eval.csv").is_file():
        seeds = pd.read_csv(run / "eval.csv")["seed"].astype(np.int64).tolist()
        return seeds if n is None else seeds[:n]
    record = read_run_record(run) or {}
    count = n if n is not None else int(record.get("config", {}).get("test_episodes", 10))
    return [int(s) for s in episode_seeds(int(record["seed"]), "test", 0, count)]


def _max_steps(run: Path) -> int | None:
    try:
        nsteps = int(((read_run_record(run) or {}).get("config") or {}).get("nsteps", 0))
    except (ValueError, TypeError, AttributeError):  # TreeFormatError is a ValueError
        return None
    return nsteps or None


def trace_run(run: str | Path, n_episodes: int | None = None) -> pd.DataFrame:
    """`trace_episodes` of a run folder's model on its test seeds (its nsteps cap included)."""
    run = Path(run)
    model, meta = load_model(run / "tree.json")
    return trace_episodes(model, meta, eval_seeds(run, n_episodes), _max_steps(run))


# ---- what differs between model classes ------------------------------------------------------------
def _action_key(trace: pd.DataFrame) -> pd.Series:
    if trace.attrs.get("discrete", "action" in trace.columns):
        return trace["action"]
    return pd.Series(np.nan, index=trace.index)


def _switches(values: pd.Series, episodes: pd.Series) -> pd.Series:
    changed = (values != values.groupby(episodes).shift()) & values.groupby(episodes).shift().notna()
    return changed.groupby(episodes).sum()


def episode_table(trace: pd.DataFrame) -> pd.DataFrame:
    """Per episode: length, return, action switches (Discrete only), leaf switches, distinct
    leaves, actions and (leaf, action) regions visited."""
    ep = trace["episode"]
    action = _action_key(trace)
    discrete = action.notna().all()
    grouped = trace.groupby("episode", sort=True)
    out = pd.DataFrame(
        {
            "seed": grouped["seed"].first(),
            "length": grouped.size(),
            "return": grouped["reward"].sum(),
            "action_switches": _switches(action, ep) if discrete else np.nan,
            "leaf_switches": _switches(trace["leaf"], ep),
            "leaves_visited": grouped["leaf"].nunique(),
            "actions_used": action.groupby(ep).nunique() if discrete else np.nan,
            "regions_visited": (trace["leaf"].astype(str) + ":" + action.astype(str)).groupby(ep).nunique()
            if discrete
            else grouped["leaf"].nunique(),
        }
    ).reset_index()
    return out[EPISODE_COLUMNS]


def _action_summary(group: pd.DataFrame, action_names: Sequence[str], discrete: bool) -> dict[str, Any]:
    if discrete:
        counts = np.bincount(group["action"].to_numpy(), minlength=len(action_names)) / max(len(group), 1)
        out: dict[str, Any] = {f"p_{a}": float(c) for a, c in zip(action_names, counts)}
        out["action"] = action_names[int(np.argmax(counts))]
        return out
    return {f"mean_{a}": float(group[f"act_{a}"].mean()) for a in action_names}


def leaf_table(trace: pd.DataFrame) -> pd.DataFrame:
    """Per leaf used: visits, share of all steps, episodes it acted in, and what it does
    (action shares and the most common action, or the mean action)."""
    names = trace.attrs.get("action_names") or _names_from(trace)
    discrete = "action" in trace.columns
    total = len(trace)
    rows = []
    for leaf, group in trace.groupby("leaf", sort=True):
        rows.append(
            {
                "leaf": int(leaf),
                "visits": len(group),
                "share": len(group) / total,
                "episodes": group["episode"].nunique(),
                **_action_summary(group, names, discrete),
            }
        )
    return pd.DataFrame(rows)


def _names_from(trace: pd.DataFrame) -> list[str]:
    if "action" in trace.columns:
        return [f"a{i}" for i in range(int(trace["action"].max()) + 1)]
    return [c[4:] for c in trace.columns if c.startswith("act_")]


# ---- phases of an episode ---------------------------------------------------------------------------
def pendulum_phase(trace: pd.DataFrame, threshold: float = BALANCE_ANGLE) -> pd.Series:
    """'balance' where the angle from upright is at most `threshold`, else 'swing-up'."""
    angle = np.arctan2(trace["obs_sin_theta"], trace["obs_cos_theta"])
    return pd.Series(np.where(np.abs(angle) <= threshold, "balance", "swing-up"), index=trace.index)


def lander_phase(trace: pd.DataFrame) -> pd.Series:
    """'ground' once a leg touches, else 'descent'."""
    contact = (trace["obs_left_leg"] > 0) | (trace["obs_right_leg"] > 0)
    return pd.Series(np.where(contact, "ground", "descent"), index=trace.index)


PHASES: dict[str, Callable[[pd.DataFrame], pd.Series]] = {
    "Pendulum": pendulum_phase,
    "LunarLander": lander_phase,
    "LunarLanderContinuous": lander_phase,
}
"""Env family -> function labelling every step of a trace with its phase."""


def phase_table(trace: pd.DataFrame, phase: Callable[[pd.DataFrame], pd.Series] | None = None) -> pd.DataFrame:
    """Per (phase, leaf): visits, the leaf's share of the phase, the phase's share of the leaf,
    what the leaf does there; on Pendulum also `pumping`, the share of its steps whose torque
    is along the angular velocity (adds energy to the swing)."""
    if phase is None:
        phase = PHASES.get(env_family(str(trace.attrs.get("env", ""))), lambda t: pd.Series("all", index=t.index))
    labels = phase(trace)
    names = trace.attrs.get("action_names") or _names_from(trace)
    discrete = "action" in trace.columns
    leaf_visits = trace.groupby("leaf").size()
    rows = []
    for (ph, leaf), group in trace.groupby([labels, trace["leaf"]], sort=True):
        row = {
            "phase": ph,
            "leaf": int(leaf),
            "visits": len(group),
            "share_of_phase": len(group) / int((labels == ph).sum()),
            "share_of_leaf": len(group) / int(leaf_visits[leaf]),
            **_action_summary(group, names, discrete),
        }
        if "act_torque" in group.columns and "obs_angular_velocity" in group.columns:
            row["pumping"] = float((group["act_torque"] * group["obs_angular_velocity"] > 0).mean())
        rows.append(row)
    return pd.DataFrame(rows)


def leaf_roles(phases: pd.DataFrame, majority: float = 2 / 3, min_share: float = 0.01) -> dict[int, str]:
    """A verb phrase per leaf from `phase_table`: the phase holding at least `majority` of its
    visits ('balances'; 'pumps energy in the swing-up' when a Pendulum leaf's torque also
    follows the velocity that often), else 'acts in several phases'. Leaves under
    `min_share` of all visits are 'is rarely used'."""
    total = phases["visits"].sum()
    roles = {}
    for leaf, group in phases.groupby("leaf", sort=True):
        if group["visits"].sum() / total < min_share:
            roles[int(leaf)] = "is rarely used"
            continue
        top = group.loc[group["share_of_leaf"].idxmax()]
        if top["phase"] == "all":
            roles[int(leaf)] = "acts throughout"
        elif top["share_of_leaf"] < majority:
            roles[int(leaf)] = "acts in several phases"
        elif top["phase"] == "swing-up" and top.get("pumping", 0) >= majority:
            roles[int(leaf)] = "pumps energy in the swing-up"
        elif top["phase"] == "balance":
            roles[int(leaf)] = "balances"
        else:
            roles[int(leaf)] = f"acts mostly in the {top['phase']} phase"
    return roles


# ---- the full rules -------------------------------------------------------------------------------
def rules_table(
    tree: Tree,
    feature_names: Sequence[str],
    action_names: Sequence[str],
    discrete: bool = True,
    visits: Sequence[int] | None = None,
    prune: bool = True,
    digits: int = 3,
) -> pd.DataFrame:
    """One row per leaf: its pre-order index, depth, path conditions (every term, joined by
    'and'), its function in full, and its visits and share when `visits` (per node, pre-order)
    are given. With `prune`, subtrees never visited are dropped first and splits that always
    went one way leave the conditions (exact on the visited inputs); indices stay the
    saved model's."""
    names = list(range(tree.n_nodes))  # the saved model's index of each node, by position
    if visits is not None and prune:
        tree, names = prune_unvisited(tree, list(visits), return_index=True)
    total = None
    if visits is not None:
        total = sum(visits[names[leaf.index]] for leaf in tree.leaves()) or 1
    rows = []

    def walk(node: Node, conditions: list[str]) -> None:
        if node.is_leaf:
            i = names[node.index]
            v = visits[i] if visits is not None else math.nan
            rows.append(
                {
                    "leaf": i,
                    "depth": len(conditions),
                    "conditions": " and ".join(conditions) or "always",
                    "rule": leaf_text(node, feature_names, action_names, discrete, digits),
                    "visits": v,
                    "share": v / total if total else math.nan,
                }
            )
            return
        eq = equation(node.fn.weights, feature_names, digits)
        walk(node.left, [*conditions, f"{eq} > 0"])  # type: ignore[arg-type]
        walk(node.right, [*conditions, f"{eq} <= 0"])  # type: ignore[arg-type]

    walk(tree.root, [])
    return pd.DataFrame(rows, columns=RULE_COLUMNS)


def rules_of_run(run: str | Path, prune: bool = True, digits: int = 3) -> pd.DataFrame:
    """`rules_table` of a run's tree.json with its stored test-episode visits (empty for an MLP)."""
    model, meta = load_model(Path(run) / "tree.json")
    if not hasattr(model, "tree"):
        return pd.DataFrame(columns=RULE_COLUMNS)
    return rules_table(
        model.tree,
        meta["feature_names"],
        meta["action_names"],
        bool(meta.get("discrete", True)),
        meta.get("visits"),
        prune,
        digits,
    )


# ---- one run, and a model-class comparison ---------------------------------------------------------
def interpret_run(
    run: str | Path, out_dir: str | Path | None = None, n_episodes: int | None = None
) -> dict[str, pd.DataFrame]:
    """Rules, leaves, phases and per-episode metrics of a run's test episodes; written as
    rules.csv, leaves.csv, phases.csv and episodes.csv into `out_dir` if given."""
    trace = trace_run(run, n_episodes)
    frames = {
        "rules": rules_of_run(run),
        "leaves": leaf_table(trace),
        "phases": phase_table(trace),
        "episodes": episode_table(trace),
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        for name, frame in frames.items():
            frame.to_csv(out / f"{name}.csv", index=False)
    return frames


SWITCH_COLUMNS = [
    "env",
    "slug",
    "experiment",
    "label",
    "seed",
    "episodes",
    "test_mean",
    "action_switches",
    "leaf_switches",
    "leaves_visited",
    "leaves_used",
    "top_leaf_share",
    "actions_used",
    "regions_visited",
    "length",
]


def switch_table(summary: pd.DataFrame, runs_dir: str | Path, n_episodes: int | None = 10) -> pd.DataFrame:
    """Per run of `summary` (experiment, env, label, seed; slug if it has one): means over its
    first test episodes of action switches, leaf switches, leaves and regions visited, plus the
    leaves used over all of them and the busiest leaf's share: what the model classes do
    differently. tree_es.study.switches.switches_latex makes the chapter's table of it."""
    rows = []
    for r in summary.itertuples(index=False):
        run = Path(runs_dir) / str(r.experiment) / f"seed{int(r.seed)}"
        trace = trace_run(run, n_episodes)
        eps = episode_table(trace)
        shares = trace["leaf"].value_counts(normalize=True)
        rows.append(
            {
                "env": r.env,
                "slug": getattr(r, "slug", r.env),
                "experiment": r.experiment,
                "label": r.label,
                "seed": int(r.seed),
                "episodes": len(eps),
                "test_mean": float(eps["return"].mean()),
                **{
                    c: float(eps[c].mean())
                    for c in (
                        "action_switches",
                        "leaf_switches",
                        "leaves_visited",
                        "actions_used",
                        "regions_visited",
                        "length",
                    )
                },
                "leaves_used": int(trace["leaf"].nunique()) if trace.attrs["kind"] != "mlp" else 0,
                "top_leaf_share": float(shares.iloc[0]) if trace.attrs["kind"] != "mlp" else math.nan,
            }
        )
    return pd.DataFrame(rows, columns=SWITCH_COLUMNS)


def describe_leaves(leaves: pd.DataFrame, phases: pd.DataFrame, discrete: bool) -> list[str]:
    """Plain sentences, one per leaf used: its share of visits, its role and what it does."""
    roles = leaf_roles(phases)
    out = []
    for r in leaves.itertuples(index=False):
        head = f"Leaf {r.leaf} takes {100 * r.share:.1f}% of the test steps and {roles.get(r.leaf, 'acts in several phases')}"
        if discrete:
            does = f"; it chooses {r.action} in {100 * getattr(r, 'p_' + r.action):.0f}% of its steps"
        else:
            means = [(c[5:], getattr(r, c)) for c in leaves.columns if c.startswith("mean_")]
            does = "; mean action " + ", ".join(f"{a} {v:.2f}" for a, v in means)
        pump = phases[(phases["leaf"] == r.leaf) & (phases["phase"] == "swing-up")]
        if "pumping" in phases.columns and not pump.empty:
            does += f", torque along the velocity in {100 * pump['pumping'].iloc[0]:.0f}% of its swing-up steps"
        out.append(head + does + ".")
    return out
