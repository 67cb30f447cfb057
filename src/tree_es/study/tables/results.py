"""The results tables (thesis ch. 3): `results_numbers` computes, per environment and model label,
the numbers every results table shows (runs, solved/total, test return mean and std over seeds,
median env steps spent and to solve, training and validation counted, median nodes, weights and
wall time); `results_latex` (one environment, or all) and `results_markdown` (results/summary.md)
only format them.
"""

from __future__ import annotations

import math

import pandas as pd

from ...experiments import env_display
from .. import budget
from ..aggregate import group_column, groups_in_order
from ..latex import cell_number, cell_steps, cell_wall, tex_escape, texttt
from .layout import footnote, missing_text, preamble, tabular

NUMBER_COLUMNS = [
    "slug",
    "env",
    "group",
    "runs",
    "expected",
    "solved",
    "test_mean",
    "test_std",
    "train_steps",
    "val_steps",
    "steps_to_solve",
    "nodes",
    "weights",
    "wall_s",
]
RESULTS_NOTE = (
    "Test return: mean ± standard deviation over seeds of each run's mean over its test episodes. "
    "Steps (train + val): medians over runs of the env steps spent training and of those spent "
    "validating (the budget limits the first). Steps to solve: median over the solved runs of the "
    "env steps, training plus validation, until the incumbent's validation score first reached the "
    "threshold. Nodes, weights and wall time: medians over runs."
)
HEADER = [
    "Model",
    "Runs",
    "Solved",
    "Test return",
    "Steps (train + val)",
    "Steps to solve (train + val)",
    "Nodes",
    "Weights",
    "Wall time",
]


# ---- numbers --------------------------------------------------------------------------------
def _median(x: pd.Series) -> float:
    x = pd.to_numeric(x, errors="coerce").dropna()
    return float(x.median()) if len(x) else math.nan


def _column(frame: pd.DataFrame, name: str) -> pd.Series:
    """A summary column, or NaNs where the summary has none (run folders from before it)."""
    return frame[name] if name in frame.columns else pd.Series(math.nan, index=frame.index, dtype=float)


def results_numbers(summary: pd.DataFrame, missing: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per environment and label (or experiment, in a sweep): the numbers of the results table.

    `runs` counts the runs in summary.csv, `expected` adds the missing ones; `test_mean` and
    `test_std` are the mean and sample standard deviation over seeds of each run's test
    mean; `train_steps` and `val_steps` the medians over runs of the env steps spent training
    and validating; `steps_to_solve` is the median over the solved runs (those whose test
    score reached the threshold) of the env steps, training plus validation
    (summary.csv train_val_steps_to_solve), until their incumbent's validation score first
    did, the same definition as the chapter's text.
    """
    missing = missing if missing is not None else pd.DataFrame(columns=["slug", "label", "experiment"])
    group = group_column(summary)
    rows = []
    for slug in dict.fromkeys(list(summary["slug"]) + list(missing.get("slug", []))):
        s = summary[summary["slug"] == slug]
        m = missing[missing["slug"] == slug]
        if s.empty and m.empty:
            continue
        env = env_display(s["env"].iloc[0], s["env_kwargs"].iloc[0]) if not s.empty else str(slug)
        keys = groups_in_order(s, group) + [k for k in dict.fromkeys(m.get(group, [])) if k not in set(s[group])]
        for key in keys:
            g = s[s[group] == key]
            scores = pd.to_numeric(g["test_mean"], errors="coerce").dropna()
            rows.append(
                {
                    "slug": slug,
                    "env": env,
                    "group": key,
                    "runs": len(g),
                    "expected": len(g) + int((m[group] == key).sum()),
                    "solved": int(g["solved"].astype(bool).sum()),
                    "test_mean": float(scores.mean()) if len(scores) else math.nan,
                    "test_std": float(scores.std(ddof=1)) if len(scores) > 1 else math.nan,
                    "train_steps": _median(_column(g, "env_steps")),
                    "val_steps": _median(_column(g, "val_env_steps")),
                    "steps_to_solve": _median(_column(g, budget.STEPS_TO_SOLVE)[g["solved"].astype(bool)]),
                    "nodes": _median(g["n_nodes"]),
                    "weights": _median(g["n_weights"]),
                    "wall_s": _median(g["wall_s"]),
                }
            )
    return pd.DataFrame(rows, columns=NUMBER_COLUMNS)


# ---- formatting -----------------------------------------------------------------------------
def _cells(r: pd.Series, tex: bool) -> list[str]:
    pm = r" $\pm$ " if tex else " ± "
    test = cell_number(r["test_mean"]) + ("" if not math.isfinite(r["test_std"]) else pm + cell_number(r["test_std"]))
    runs = f"{r['runs']}" if r["runs"] == r["expected"] else f"{r['runs']} of {r['expected']}"
    name = tex_escape(r["group"]) if tex else str(r["group"])
    return [
        name,
        runs,
        f"{r['solved']}/{r['runs']}",
        test,
        f"{cell_steps(r['train_steps'])} + {cell_steps(r['val_steps'])}",
        cell_steps(r["steps_to_solve"]),
        cell_number(r["nodes"], 0),
        cell_number(r["weights"], 0),
        cell_wall(r["wall_s"]),
    ]


def results_latex(numbers: pd.DataFrame, missing: pd.DataFrame, slug: str | None = None) -> str:
    """The results table (booktabs) of one environment, or of all with an Environment column."""
    rows = numbers if slug is None else numbers[numbers["slug"] == slug]
    note = RESULTS_NOTE.replace("±", r"$\pm$")
    if slug is None:
        header = ["Environment", *HEADER]
        blocks = []
        for _slug, g in rows.groupby("slug", sort=False):
            block = [
                [tex_escape(g["env"].iloc[0]) if i == 0 else "", *_cells(r, True)]
                for i, (_, r) in enumerate(g.iterrows())
            ]
            blocks.append(block)
        caption, label, align = "Results of every environment and model.", "tab:results", "llrrrrrrrr"
    else:
        header = HEADER
        blocks = [[_cells(r, True) for _, r in rows.iterrows()]]
        env = rows["env"].iloc[0] if len(rows) else slug
        caption = f"{texttt(env)}: results per model."
        label, align = f"tab:results-{slug}", "lrrrrrrrr"
    lines = preamble("results/summary.csv", caption, label) + tabular(header, blocks, align)
    return "\n".join(lines + footnote([note, missing_text(missing, slug, tex=True)])) + "\n"


def results_markdown(
    numbers: pd.DataFrame,
    missing: pd.DataFrame,
    source: str = "Generated by tree_es.study.tables from results/summary.csv; do not edit.",
) -> str:
    """results/summary.md: the results tables of every environment in Markdown."""
    lines = ["# Results", "", source, ""]
    for slug, g in numbers.groupby("slug", sort=False):
        lines += [
            f"## {g['env'].iloc[0]}",
            "",
            "| " + " | ".join(HEADER) + " |",
            "|" + "---|" + "---:|" * (len(HEADER) - 1),
        ]
        lines += ["| " + " | ".join(_cells(r, False)) + " |" for _, r in g.iterrows()]
        note = missing_text(missing, slug)
        lines += ([""] + [note] if note else []) + [""]
    lines += [RESULTS_NOTE, ""]
    return "\n".join(lines)
