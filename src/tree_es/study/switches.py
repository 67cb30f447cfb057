"""What differs between the model classes on their test episodes (thesis ch. 3, the hypothesis on
discrete tasks): argmax policies are piecewise constant too, so instead of continuity the chapter
compares what the models do. `write_switches` replays the first test episodes of every main run
(tree_es.study.interpret.switch_table) and `switches_latex` tabulates, per environment and model,
action and leaf switches per episode, leaves used, regions visited, the busiest leaf's share and
the episode length (paper/tables/switches.tex, in the section "Across environments").
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..config import ConfigError
from ..policy import check_env_id
from .aggregate import TREE_PREFIX, group_column, groups_in_order, main_runs
from .latex import NO_CELL, cell_number, fmt_int, join, tex_escape, texttt
from .paper.data import load_summary

SWITCH_EPISODES = 10
"""Test episodes per run the switch table replays (all of a run's own where it has fewer)."""
SWITCH_EPISODES_LONG = 2
"""... on environments whose episodes may last more than LONG_EPISODE_STEPS steps (BipedalWalker-v3:
1,600), so the table's job stays under a minute with the shipped walker runs (docs/paper.md)."""
LONG_EPISODE_STEPS = 1000
SWITCH_HEADER = [
    "Environment",
    "Model",
    "Runs",
    "Action switches",
    "Leaf switches",
    "Leaves used",
    "Regions",
    "Busiest leaf",
    "Length",
]
SWITCH_MEANS = [
    "episodes",
    "action_switches",
    "leaf_switches",
    "leaves_used",
    "regions_visited",
    "top_leaf_share",
    "length",
]
SWITCH_NOTE = (
    "Action switches: steps per episode whose action differs from the step before (discrete actions "
    "only). Leaf switches: the same for the leaf that acts. Leaves used: distinct leaves acting in a "
    "run's replayed episodes. Regions: distinct regions an episode visits. Busiest leaf: the most "
    "visited leaf's share of the steps. Leaf columns: trees only. Length: steps per episode."
)


def switch_episodes(env_id: str, n_episodes: int = SWITCH_EPISODES, long_episodes: int = SWITCH_EPISODES_LONG) -> int:
    """Test episodes per run to replay on `env_id`: `long_episodes` where its time limit exceeds
    LONG_EPISODE_STEPS, else `n_episodes` (also for an env without a registered spec)."""
    try:
        limit = check_env_id(env_id).max_episode_steps
    except ConfigError:
        limit = None
    return long_episodes if limit is not None and limit > LONG_EPISODE_STEPS else n_episodes


def switch_means(switches: pd.DataFrame) -> pd.DataFrame:
    """Per environment (slug) and model label (experiment where a sweep shares a label), in
    table order: runs and the means over runs of switch_table's columns."""
    group = group_column(switches)
    rows = []
    for slug in dict.fromkeys(switches["slug"]):
        s = switches[switches["slug"] == slug]
        for key in groups_in_order(s, group):
            g = s[s[group] == key]
            means = {c: float(pd.to_numeric(g[c], errors="coerce").mean()) for c in SWITCH_MEANS}
            rows.append(
                {
                    "slug": slug,
                    "env": g["env"].iloc[0],
                    "group": key,
                    "label": g["label"].iloc[0],
                    "runs": len(g),
                    **means,
                }
            )
    return pd.DataFrame(rows, columns=["slug", "env", "group", "label", "runs", *SWITCH_MEANS])


def _switch_cells(r: pd.Series) -> list[str]:
    tree = str(r["label"]).startswith(TREE_PREFIX)
    share = cell_number(100 * r["top_leaf_share"], 0) if tree else NO_CELL
    return [
        tex_escape(r["group"]),
        str(r["runs"]),
        cell_number(r["action_switches"]),
        cell_number(r["leaf_switches"]) if tree else NO_CELL,
        cell_number(r["leaves_used"]) if tree else NO_CELL,
        cell_number(r["regions_visited"]),
        share if share == NO_CELL else share + r"\%",
        cell_number(r["length"], 0),
    ]


def _episodes_text(switches: pd.DataFrame, n_episodes: int, long_episodes: int) -> str:
    """How many test episodes per run the table replayed: the cap, the long envs' cap, fewer."""
    caps = {env: switch_episodes(env, n_episodes, long_episodes) for env in dict.fromkeys(switches["env"])}
    long_envs = [texttt(env) for env, cap in caps.items() if cap != n_episodes]
    text = f"its first {n_episodes} test episodes"
    if long_envs:
        text += f" ({long_episodes} on {join(long_envs)}, whose episodes may last more than {fmt_int(LONG_EPISODE_STEPS)} steps)"
    fewer = pd.to_numeric(switches["episodes"]) < switches["env"].map(caps)
    return text + (", or all of them where a run has fewer" if fewer.any() else "")


def switches_latex(
    switches: pd.DataFrame,
    names: dict[str, str] | None = None,
    n_episodes: int = SWITCH_EPISODES,
    long_episodes: int = SWITCH_EPISODES_LONG,
    source: str = "results/summary.csv and results/runs",
) -> str:
    """The switch table's body (caption, label tab:switches, booktabs tabular, note) of
    tree_es.study.interpret.switch_table's rows: one row per environment and model with the
    means over its runs; `names` maps slugs to the environments' readable names."""
    from .tables.layout import footnote, preamble, tabular

    names = names or {}
    means = switch_means(switches)
    blocks = [
        [
            [tex_escape(names.get(slug, g["env"].iloc[0])) if i == 0 else "", *_switch_cells(r)]
            for i, (_, r) in enumerate(g.iterrows())
        ]
        for slug, g in means.groupby("slug", sort=False)
    ]
    episodes = (
        _episodes_text(switches, n_episodes, long_episodes)
        if len(switches)
        else f"its first {n_episodes} test episodes"
    )
    caption = (
        "What differs between the model classes on the test episodes: per environment and model, the "
        f"means over runs of each run's means over {episodes}. For discrete actions the linear and MLP "
        "policies are piecewise constant too (the argmax of their action scores), so what differs is how "
        "many pieces a policy uses and how often it moves between them. A region is a (leaf, action) pair: "
        "the states in which that leaf chooses that action (a linear or MLP policy, a single piece, has "
        "one region per action); on continuous actions a region is a leaf."
    )
    lines = [
        f"% Generated by tree_es.study.switches from {source}; do not edit.",
        *preamble(source, caption, "tab:switches")[1:],
    ]
    if blocks:
        lines += tabular(SWITCH_HEADER, blocks, "llrrrrrrr")
    else:
        lines.append(r"\emph{No runs to replay.}")
    return "\n".join(lines + footnote([SWITCH_NOTE])) + "\n"


def write_switches(
    summary_csv: str | Path,
    runs_dir: str | Path,
    out_tex: str | Path,
    n_episodes: int = SWITCH_EPISODES,
    long_episodes: int = SWITCH_EPISODES_LONG,
) -> pd.DataFrame:
    """Replay the first test episodes of every main run of the summary (`switch_episodes` per
    env) and write paper/tables/switches.tex; returns switch_table's rows."""
    from .interpret import SWITCH_COLUMNS, switch_table

    summary = main_runs(load_summary(pd.read_csv(summary_csv)))
    frames = [
        switch_table(runs, runs_dir, switch_episodes(str(runs["env"].iloc[0]), n_episodes, long_episodes))
        for _, runs in summary.groupby("slug", sort=False)
    ]
    switches = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=SWITCH_COLUMNS)
    names = dict(zip(summary["slug"], summary["env_key"]))
    out = Path(out_tex)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        switches_latex(
            switches,
            names,
            n_episodes,
            long_episodes,
            Path(summary_csv).as_posix() + " and " + Path(runs_dir).as_posix(),
        )
    )
    return switches
