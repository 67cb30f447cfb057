"""Generated passages of the results chapter (thesis ch. 3): the environment list of the
setup (`write_setup`) and one results section per environment (`write_sections`).

Sections hold figure includes (captions from the figure registry,
tree_es.study.figures.FIGURES), table inputs and the sentences of
tree_es.study.paper.prose, every number a macro of numbers.tex. paper/thesis.tex only
``\\input``s these files, so the chapter fits whichever environments and models a config runs.

An env's section reports the study's comparison (role model rows) and how often its trees
grew; its growth figure is left out when none grew. An env with growth variants (role
growth) gets a growth comparison (its growth table and figure) at the end of its section.
Runs of the shipped tables that results/ lacks are named, never a reason to fail.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from ..aggregate import TREE_PREFIX, growth_runs, main_runs, read_missing
from ..figures.registry import CONVENTIONS, kind_of
from ..latex import brace_macros, isnan, letters, tex_escape, textsf, texttt
from .data import EnvFacts, column, env_facts, envs_in_order, labels_in_order, load_summary, median
from .growth_prose import growth_comparison_sentence, growth_sentence
from .prose import env_sentences

ROLLOUT_CAPTION = (
    r"a test episode of the run the tree figure shows (\ShownRunLabel{e}, seed \ShownRunSeed{e}), "
    r"frames evenly spaced in time."
)

ACROSS_TEXT = (
    "The tables and figures of this section span the environments: the pre-registered primary "
    "comparisons, the probability of improvement of every tree variant over every baseline "
    "(exploratory), the test scores pooled on fixed anchors, how often the trees grew, and what the "
    "models do on their test episodes. The discussion below reads them."
)
"""The prose of the section "Across environments", before its tables and figures."""


def figure_caption(stem: str, env: str | None = None) -> str:
    """Caption of a generated figure, from its kind's registry entry (the stem's first part)."""
    kind = kind_of(stem)
    name = stem.split("_", 1)[0]
    text = kind.caption if kind is not None else f"{tex_escape(name.capitalize())}."
    return f"{texttt(env)}: {text}" if env else text


def env_of(path: str | Path, slugs: Sequence[str]) -> str | None:
    """The env slug a figure or table belongs to (``{kind}_{slug}.ext``), or None if none."""
    stem = Path(path).stem
    hits = [slug for slug in slugs if stem.endswith("_" + slug)]
    return max(hits, key=len) if hits else None


def _rel(path: Path, base: Path) -> str:
    return Path(os.path.relpath(path, base)).as_posix()


def _table_lines(table: Path, base: Path) -> list[str]:
    """Input a generated table; wrap it in a float unless it is one already.

    ``[tbp]``, not ``h``: a table goes to the top or bottom of a page, never between the
    lines of a paragraph.
    """
    ref = _rel(table, base)
    text = table.read_text() if table.exists() else ""
    if table.exists() and r"\caption" not in text:  # a table with nothing to show (a comment alone)
        return []
    if r"\begin{table" in text or r"\begin{longtable" in text:
        return [rf"\input{{{ref}}}", ""]
    return [r"\begin{table}[tbp]", r"\centering\FitTabular", rf"\input{{{ref}}}", r"\end{table}", ""]


TALL_FIGURES = ("tree",)
"""Figure kinds printed up to half the text height (tree_es.study.figures.tree.PRINT_HEIGHT),
so their text stays legible; the others are capped at 0.3 of it, two to a page with text."""


def _figure(path: Path, base: Path, caption: str, label: str, where: str = "tbp") -> list[str]:
    """A figure float, capped in height so two fit on a page with text (tall kinds: one)."""
    kind = kind_of(path.stem)
    height = "0.5" if kind is not None and kind.name in TALL_FIGURES else "0.3"
    return [
        rf"\begin{{figure}}[{where}]",
        r"\centering",
        rf"\includegraphics[width=\linewidth,height={height}\textheight,keepaspectratio]{{{_rel(path, base)}}}",
        rf"\caption{{{caption}}}",
        rf"\label{{{label}}}",
        r"\end{figure}",
        "",
    ]


def _facts(facts: Mapping[str, EnvFacts] | None, env: str, group: pd.DataFrame) -> EnvFacts:
    return (facts or {}).get(env) or env_facts(group["env"].iloc[0], group["env_kwargs"].iloc[0])


def _grew(frame: pd.DataFrame) -> bool:
    return bool((pd.to_numeric(column(frame, "growths"), errors="coerce").fillna(0) > 0).any())


def _growth_block(
    e: str, slug: str, everything: pd.DataFrame, tables: list[Path], figures: list[Path], base: Path
) -> list[str]:
    """An env's growth comparison: a paragraph, its growth table and (if any run grew) its figure."""
    frame = growth_runs(everything, slug)
    grew = _grew(frame)
    lines = [r"\paragraph{Growth comparison}", brace_macros(growth_comparison_sentence(e, slug, grew)) + "\n"]
    for table in tables:
        lines += _table_lines(table, base)
    for fig in figures if grew else []:
        lines += _figure(fig, base, figure_caption(fig.stem, group_env(everything, slug)), f"fig:{letters(fig.stem)}")
    return lines


def group_env(frame: pd.DataFrame, slug: str) -> str:
    """The display name of an env of the summary."""
    return str(frame[frame["slug"] == slug]["env_key"].iloc[0])


def _env_section(
    env: str,
    group: pd.DataFrame,
    facts: EnvFacts,
    tables: list[Path],
    figures: list[Path],
    base: Path,
    level: str,
    everything: pd.DataFrame | None = None,
) -> list[str]:
    """One env's section: heading, sentences, its tables, its figures (the rollout last), and
    the growth comparison where the env has growth variants (rows of `everything`)."""
    e = group["env_id"].iloc[0]
    slug = group["slug"].iloc[0]
    everything = group if everything is None else everything
    lines = ["", rf"\{level}{{{texttt(env)}}}\label{{sec:results-{e}}}", ""]
    lines += [brace_macros(t) + "\n" for t in env_sentences(e, group, facts.action == "discrete")]
    trees = group[group["label"].astype(str).str.startswith(TREE_PREFIX)]
    if len(trees):
        lines.append(brace_macros(growth_sentence(e)) + "\n")
    growth_tables = [t for t in tables if t.stem == f"growth_{slug}"]
    growth_figures = [f for f in figures if f.stem == f"growthrules_{slug}"]
    tables = [t for t in tables if t not in growth_tables]
    figures = [f for f in figures if f not in growth_figures and not (f.stem == f"growth_{slug}" and not _grew(trees))]
    for table in tables:
        lines += _table_lines(table, base)
    for fig in sorted(figures, key=lambda p: (p.stem.startswith("rollout"), p.name)):
        if fig.stem.startswith("rollout"):
            # a filmstrip is short: top or bottom of a text page, never a float page of its own
            lines += _figure(
                fig,
                base,
                f"{texttt(env)}: " + ROLLOUT_CAPTION.replace("{e}", e),
                f"fig:{letters(fig.stem)}",
                where="tb",
            )
        else:
            lines += _figure(fig, base, figure_caption(fig.stem, env), f"fig:{letters(fig.stem)}")
    if growth_tables or growth_figures:
        lines += _growth_block(e, slug, everything, growth_tables, growth_figures, base)
    return lines + [r"\clearpage"]


def _growth_only_section(
    slug: str,
    everything: pd.DataFrame,
    tables: Sequence[Path],
    figures: Sequence[Path],
    base: Path,
    level: str,
) -> list[str]:
    """The section of an env whose only runs are a growth comparison's (no main rows yet)."""
    group = everything[everything["slug"] == slug]
    env = str(group["env_key"].iloc[0])
    e = group["env_id"].iloc[0]
    lines = ["", rf"\{level}{{{texttt(env)}}}\label{{sec:results-{e}}}", ""]
    lines.append(
        "Only the growth comparison of this environment has runs here; the runs of its main rows are "
        "not in the results yet, so it has no results of its own.\n"
    )
    lines += _growth_block(
        e,
        slug,
        everything,
        [t for t in tables if t.stem == f"growth_{slug}"],
        [p for p in figures if p.stem == f"growthrules_{slug}"],
        base,
    )
    return [*lines, r"\clearpage"]


def _across_section(tables: Sequence[Path], figures: Sequence[Path], base: Path, level: str) -> list[str]:
    """The closing section "Across environments": the tables and figures of no single env (none: nothing)."""
    if not tables and not figures:
        return []
    lines = ["", rf"\{level}{{Across environments}}\label{{sec:results-all}}", "", ACROSS_TEXT, ""]
    for table in tables:
        lines += _table_lines(table, base)
    for fig in figures:
        lines += _figure(fig, base, figure_caption(fig.stem), f"fig:{letters(fig.stem)}")
    return [*lines, r"\clearpage"]


def write_sections(
    summary_csv: str | Path,
    out_tex: str | Path,
    figures: Sequence[str | Path] = (),
    tables: Sequence[str | Path] = (),
    base: str | Path = "paper",
    facts: Mapping[str, EnvFacts] | None = None,
    level: str = "subsection",
    missing_csv: str | Path | None = None,
) -> list[str]:
    """Write paper/generated/results_sections.tex, one section per env; return the env keys.

    `figures` (PDFs) and `tables` (.tex) are the generated files; each goes to the section of
    the env whose slug ends its name (``curves_LunarLander-v3.pdf``), the rollout filmstrip
    last, and those of no env (e.g. cross-env figures) to a closing section "Across
    environments" (tables/hyperparameters.tex is input by thesis.tex itself). Paths are
    written relative to `base`, the folder latexmk runs in. Runs of results/missing.csv whose
    environment has no run at all (a shipped table not yet run) are named at the end.
    """
    everything = load_summary(pd.read_csv(summary_csv))
    frame = main_runs(everything)
    base = Path(base)
    slugs = list(dict.fromkeys(frame["slug"]))
    figure_paths = [Path(f) for f in figures if Path(f).suffix == ".pdf"]
    table_paths = [Path(t) for t in tables if Path(t).stem != "hyperparameters"]
    lines = [f"% Generated by tree_es.study.paper.sections from {Path(summary_csv).as_posix()}; do not edit."]
    lines += ["", brace_macros(CONVENTIONS), ""]  # what every figure shares, said once
    for env in envs_in_order(frame):
        group = frame[frame["env_key"] == env]
        slug = group["slug"].iloc[0]
        lines += _env_section(
            env,
            group,
            _facts(facts, env, group),
            [t for t in table_paths if env_of(t, slugs) == slug],
            [p for p in figure_paths if env_of(p, slugs) == slug],
            base,
            level,
            everything,
        )
    for slug in growth_only(everything, slugs):
        slugs.append(slug)
        lines += _growth_only_section(slug, everything, table_paths, figure_paths, base, level)
    rest_tables = [t for t in table_paths if env_of(t, slugs) is None]
    rest_figures = [p for p in figure_paths if env_of(p, slugs) is None]
    lines += _across_section(rest_tables, rest_figures, base, level)
    absent = absent_envs_text(read_missing(missing_csv) if missing_csv else None, set(slugs))
    if absent:
        lines += ["", rf"\{level}{{Runs not yet available}}\label{{sec:results-absent}}", "", absent]
    out = Path(out_tex)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return envs_in_order(frame)


def growth_only(everything: pd.DataFrame, slugs: Sequence[str]) -> list[str]:
    """Envs with growth-variant runs but no run of the comparison (`slugs`: those with one)."""
    roles = everything["role"].fillna("model") if "role" in everything.columns else None
    if roles is None:
        return []
    return [s for s in dict.fromkeys(everything.loc[roles != "model", "slug"]) if s not in set(slugs)]


def absent_envs_text(missing: pd.DataFrame | None, present: set[str]) -> str | None:
    """A paragraph naming the environments of missing.csv with no run in the summary, and their runs."""
    if missing is None or missing.empty:
        return None
    rows = missing[~missing["slug"].isin(present)]
    if rows.empty:
        return None
    parts = []
    for slug, g in rows.groupby("slug", sort=False):
        names = ", ".join(f"{e}/seed{s}" for e, s in zip(g["experiment"], g["seed"]))
        parts.append(f"{texttt(slug)} ({len(g)} run{'s' if len(g) != 1 else ''}: {tex_escape(names)})")
    return (
        "No run of these environments is in the results yet, so they have no section: "
        + "; ".join(parts)
        + ". Their run folders are expected under \\texttt{results/runs/}."
    )


def _space(e: str, facts: EnvFacts) -> str:
    if facts.action == "discrete":
        return rf"\NumObs{e} observations and \NumActions{e} discrete actions"
    if facts.action == "continuous":
        dims = "dimension" if facts.n_act == 1 else "dimensions"
        return rf"\NumObs{e} observations and \NumActions{e} continuous action {dims}"
    return "spaces as registered in Gymnasium"


def _validation(e: str, group: pd.DataFrame) -> str:
    """The validation steps on top of the training budget, when the runs record them."""
    if pd.to_numeric(column(group, "val_env_steps"), errors="coerce").notna().any():
        return rf", validation taking a median of \MedianValEnvSteps{e} more"
    return ""


def write_setup(summary_csv: str | Path, out_tex: str | Path, facts: Mapping[str, EnvFacts] | None = None) -> None:
    """Write paper/generated/setup_envs.tex: an itemised list of the environments run."""
    frame = main_runs(load_summary(pd.read_csv(summary_csv)))
    lines = [
        f"% Generated by tree_es.study.paper.sections from {Path(summary_csv).as_posix()}; do not edit.",
        r"\begin{itemize}",
    ]
    for env in envs_in_order(frame):
        group = frame[frame["env_key"] == env]
        e = group["env_id"].iloc[0]
        labels = ", ".join(textsf(lab) for lab in labels_in_order(group["label"]))
        if isnan(median(column(group, "solve_threshold"))):
            solved = "no solve threshold"
        else:
            solved = rf"solved at a test score of \SolveThreshold{e}"
        lines.append(
            brace_macros(
                rf"\item \EnvName{e}: {_space(e, _facts(facts, env, group))}; {solved}; a budget of \Budget{e} "
                rf"training environment steps per run{_validation(e, group)}; models {labels}; seeds \Seeds{e}."
            )
        )
    lines.append(r"\end{itemize}")
    out = Path(out_tex)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
