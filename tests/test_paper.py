"""tree_es.study.paper and tree_es.study.latex: macro names, exact macro values from a hand-made summary, and the LaTeX build."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from tree_es.study import latex, primary
from tree_es.study.paper import build, comparisons, data, growth_prose, prose, sections, setup_prose
from tree_es.study.paper import numbers as macros
from tree_es.study.significance import Verdict

PAPER_DIR = Path(__file__).resolve().parents[1] / "paper"
HARDWARE = {"cores": "2", "cpu": "Test CPU @ 1.00GHz", "memory_gib": "24", "os": "Linux 6.1"}
SOFTWARE = {"python": "3.11.7", "gymnasium": "1.4.0"}
FACTS = {
    "CartPole-v1": data.EnvFacts("discrete", 4, 2),
    "Pendulum-v1": data.EnvFacts("continuous", 3, 1),
}
needs_latex = pytest.mark.skipif(
    bool(build.latex_missing()),
    reason="latexmk/pdflatex not installed (apt-get install -y --no-install-recommends "
    "latexmk texlive-latex-recommended); .ci/run installs them",
)


def _run(experiment, env, label, seed, test_mean, solved, steps_to_solve=math.nan, **kw):
    model = label.split("/")[0]
    row = dict(
        experiment=experiment,
        env=env,
        env_kwargs="{}",
        model=model,
        leaf=label.split("/")[1] if "/" in label else "linear",
        label=label,
        seed=seed,
        popsize=8,
        sigma0=0.5,
        episodes=5,
        patience=20,
        max_nodes=15,
        init_depth=0,
        growth="random" if model == "tree" else "off",
        max_env_steps=1_000_000,
        test_episodes=100,
        test_mean=test_mean,
        test_std=1.0,
        solved=solved,
        solve_threshold=475.0 if env == "CartPole-v1" else math.nan,
        env_steps=100_000 + seed,
        val_env_steps=20_000,
        train_val_env_steps=120_000 + seed,
        wall_s=600.0 if env == "CartPole-v1" else 900.0,
        workers=2,
        steps_to_solve=steps_to_solve,
        train_val_steps_to_solve=steps_to_solve + 5_000,
        wall_to_solve=120.0 if solved else math.nan,
        n_nodes=3 if model == "tree" else math.nan,
        n_nodes_pruned=1 if model == "tree" else math.nan,
        n_weights=20,
        depth=1 if model == "tree" else math.nan,
        generations=50,
    )
    row.update(kw)
    return row


def hand_summary() -> pd.DataFrame:
    """13 runs: CartPole (tree/linear = tree/perceptron, mlp far below), Pendulum (tree beats linear)."""
    rows = []
    for s, (t, ok, steps) in enumerate([(500.0, True, 10_000), (480.0, True, 30_000), (300.0, False, math.nan)]):
        rows.append(_run("cp_tree", "CartPole-v1", "tree/linear", s, t, ok, steps))
        rows.append(_run("cp_perc", "CartPole-v1", "tree/perceptron", s, t, ok, steps))
    for s, t in enumerate([100.0, 200.0, 150.0]):
        rows.append(_run("cp_mlp", "CartPole-v1", "mlp", s, t, False))
    for s, t in enumerate([-150.0, -160.0]):
        rows.append(_run("pd_tree", "Pendulum-v1", "tree/linear", s, t, False))
    for s, t in enumerate([-1200.0, -1300.0]):
        rows.append(_run("pd_lin", "Pendulum-v1", "linear", s, t, False))
    return pd.DataFrame(rows)


@pytest.fixture
def summary_csv(tmp_path: Path) -> Path:
    path = tmp_path / "summary.csv"
    hand_summary().to_csv(path, index=False)
    return path


@pytest.fixture
def numbers(summary_csv: Path, tmp_path: Path) -> dict[str, str]:
    return macros.write_numbers(summary_csv, tmp_path / "numbers.tex", HARDWARE, SOFTWARE, reps=200, facts=FACTS)


# -- names and formats ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "env, kwargs, name",
    [
        ("LunarLander-v3", None, "LunarLanderVThree"),
        ("CartPole-v1", "{}", "CartPoleVOne"),
        ("BipedalWalkerHardcore-v3", None, "BipedalWalkerHardcoreVThree"),
        ("BipedalWalker-v3", '{"hardcore": true}', "BipedalWalkerVThreeHardcore"),
        ("LunarLander-v3", {"continuous": False}, "LunarLanderVThreeNotContinuous"),
        ("LunarLander-v3", {"gravity": -9.5}, "LunarLanderVThreeGravityMinusNinePointFive"),
    ],
)
def test_env_macro_is_letters_only(env, kwargs, name):
    assert latex.env_macro(env, kwargs) == name


@pytest.mark.parametrize(
    "label, name",
    [("tree/linear", "TreeLinear"), ("tree/perceptron", "TreePerceptron"), ("linear", "Linear"), ("mlp", "Mlp")],
)
def test_label_macro(label, name):
    assert latex.label_macro(label) == name


@pytest.mark.parametrize(
    "n, words",
    [(0, "Zero"), (3, "Three"), (21, "TwentyOne"), (100, "OneHundred"), (1999, "OneThousandNineHundredNinetyNine")],
)
def test_spell_number(n, words):
    assert latex.spell_number(n) == words


def test_formats():
    assert latex.fmt_number(-3.14159, 1) == r"\ensuremath{-}3.1"
    assert latex.fmt_number(-0.01, 1) == "0.0"
    assert latex.fmt_number(math.nan) == latex.MISSING
    assert latex.fmt_int(1234567) == r"1\,234\,567"
    assert latex.fmt_steps(2_345_678) == "2.35 million"
    assert latex.fmt_percent(2 / 3) == r"67\%"
    assert [latex.fmt_duration(x) for x in (42, 750, 9000)] == ["42 seconds", "12.5 minutes", "2.5 hours"]
    assert latex.fmt_seeds([2, 0, 1, 3]) == "0--3"
    assert latex.fmt_seeds([0, 5]) == "0 and 5"
    assert latex.fmt_seeds([0, 5, 7]) == "0, 5, and 7"
    assert latex.tex_escape("a_b & 50%") == r"a\_b \& 50\%"


def test_one_phrase_per_verdict_kind_and_per_effect():
    assert set(prose.VERDICT_PHRASES) == set(Verdict)
    assert len(set(prose.VERDICT_PHRASES.values())) == len(Verdict)
    assert set(prose.EFFECT_PHRASES) == set(prose.Effect)
    assert len(set(prose.EFFECT_PHRASES.values())) == len(prose.Effect)


@pytest.mark.parametrize(
    "poi, lo, hi, kind",
    [
        (1.0, 1.0, 1.0, prose.Effect.ABOVE_ALL),
        (0.0, 0.0, 0.0, prose.Effect.BELOW_ALL),
        (0.8, 0.6, 1.0, prose.Effect.ABOVE),
        (0.2, 0.0, 0.4, prose.Effect.BELOW),
        (0.6, 0.2, 0.9, prose.Effect.OVERLAP),
        (math.nan, math.nan, math.nan, prose.Effect.NONE),
    ],
)
def test_effects_follow_the_probability_of_improvement(poi, lo, hi, kind):
    assert prose.effect(poi, lo, hi) is kind


def test_a_probability_of_improvement_of_one_never_reads_as_a_tie():
    phrase = prose.EFFECT_PHRASES[prose.effect(1.0, 1.0, 1.0)]
    assert phrase == "all scored above every run of"
    assert "told apart" not in " ".join([*prose.EFFECT_PHRASES.values(), *prose.VERDICT_PHRASES.values()])


# -- exact macro values --------------------------------------------------------------------


def test_global_macros(numbers):
    assert numbers["NumRuns"] == "13"
    assert numbers["NumEnvs"] == "2"
    assert numbers["NumExperiments"] == "5"
    assert numbers["SeedRange"] == "0--2"
    assert numbers["NumSolved"] == "4"
    # 9 CartPole runs of 600 s and 4 Pendulum runs of 900 s: 9000 s; two workers each.
    assert numbers["TotalRunHours"] == "2.5"
    assert numbers["TotalWorkerHours"] == "5.0"
    # 13 runs of 100 000 + seed training steps (seeds sum to 11) and 20 000 validation steps each
    assert numbers["TotalTrainEnvSteps"] == "1.30 million" and numbers["TotalValEnvSteps"] == r"260\,000"
    assert numbers["TotalEnvSteps"] == "1.56 million"  # training + validation
    assert numbers["FlatSharePct"] == r"5\%"
    assert numbers["HardwareCores"] == "2"
    assert numbers["HardwareCpu"] == "Test CPU @ 1.00GHz"
    assert numbers["VersionGymnasium"] == "1.4.0"
    assert numbers["CfgPopsize"] == "8"
    assert numbers["CfgMaxEnvSteps"] == "1.00 million"
    assert numbers["CfgGrowth"] == "random"  # over tree runs only: the baselines never grow
    assert numbers["TotalWorkerTime"] == "5.0 hours"
    assert numbers["TimeSpent"] == (
        "2.5 hours of wall time summed over runs (a median of 10.0 minutes per run, the longest 15.0 minutes), "
        "or 5.0 hours of worker time (each run's wall time times its workers)"
    )
    assert numbers["SeedsByRow"] == r"0--2 on \texttt{CartPole-v1}; 0 and 1 on \texttt{Pendulum-v1}"
    assert numbers["MedianRunTime"] == "10.0 minutes"
    assert numbers["ConfidencePct"] == r"95\%"
    assert numbers["EnvList"] == r"\texttt{CartPole-v1} and \texttt{Pendulum-v1}"


def test_env_and_label_macros(numbers):
    assert numbers["BestTestCartPoleVOne"] == "500.0"
    assert numbers["BestTestPendulumVOne"] == r"\ensuremath{-}150.0"
    assert numbers["SolveThresholdCartPoleVOne"] == "475"
    assert numbers["SolvedFracCartPoleVOneTreeLinear"] == "2/3"
    assert numbers["SolvedPctCartPoleVOneTreeLinear"] == r"67\%"
    assert numbers["SolvedPctCartPoleVOneMlp"] == r"0\%"
    assert numbers["MedianTestCartPoleVOneTreeLinear"] == "480.0"
    # training + validation (10 000 + 5 000 and 30 000 + 5 000), the training part apart
    assert numbers["MedianStepsToSolveCartPoleVOneTreeLinear"] == r"25\,000"
    assert numbers["MedianTrainStepsToSolveCartPoleVOneTreeLinear"] == r"20\,000"
    assert numbers["MedianEnvStepsCartPoleVOneTreeLinear"] == r"120\,001"
    assert numbers["MedianTrainEnvStepsCartPoleVOneTreeLinear"] == r"100\,001"
    assert numbers["MedianValEnvStepsCartPoleVOne"] == r"20\,000"
    assert numbers["CurvesAtEndCartPoleVOne"] == ""  # no curves given: nothing said
    assert numbers["CurveStateCartPoleVOneMlp"] == latex.MISSING
    assert numbers["MedianStepsToSolveCartPoleVOneMlp"] == latex.MISSING
    assert numbers["MedianNodesCartPoleVOneTreeLinear"] == "3"
    assert numbers["MedianNodesPrunedCartPoleVOneTreeLinear"] == "1"
    assert numbers["NumActionsCartPoleVOne"] == "2"
    assert numbers["ActionSpacePendulumVOne"] == "continuous"


def test_effect_macros(numbers):
    # Every tree/linear run beats every mlp run: P = 1, and the words say so; no test, no verdict
    assert numbers["PoiCartPoleVOneTreeLinearVsMlp"] == "1.00"
    assert numbers["EffectCartPoleVOneTreeLinearVsMlp"] == "all scored above every run of"
    assert numbers["TreeVsMlpEffectCartPoleVOne"] == "all scored above every run of"
    assert numbers["TreeVsLinearEffectCartPoleVOne"] == prose.EFFECT_PHRASES[prose.Effect.NONE]
    assert not [k for k in numbers if k.startswith(("TestP", "Verdict")) or "PHolm" in k]
    assert numbers["HypothesisReadingPendulumVOne"] == prose.READINGS["support"]
    assert numbers["NumEnvsWithMlp"] == "1" and numbers["NumEnvsWithLinear"] == "1"
    assert numbers["ComparisonPendulumVOne"] == (
        r"the runs of the best tree variant, \textsf{tree/linear}, all scored above every run of the "
        r"linear policy (probability of improvement 1.00, 95\% CI 1.00 to 1.00)"
    )
    assert numbers["MissingBaselinesPendulumVOne"] == "No run of the MLP was made on this environment."
    assert numbers["MissingBaselinesCartPoleVOne"] == "No run of the linear policy was made on this environment."
    assert numbers["IqmComparisonPendulumVOne"] == (
        r"the best tree variant reached \ensuremath{-}155.0 and the linear policy \ensuremath{-}1250.0"
    )
    assert numbers["ExploratoryReading"] == (
        "In the exploratory comparisons, against the linear policy, on 1 environment, the best tree's runs "
        "lay above its runs on 1, overlapped with them on 0 and lay below them on 0; against the MLP, on 1 "
        "environment, the best tree's runs lay above its runs on 1, overlapped with them on 0 and lay below "
        "them on 0."
    )


def test_an_unregistered_family_prints_no_verdict(numbers):
    assert numbers["NumPrimary"] == "0"
    assert numbers["PrimaryReading"].startswith("The primary family of comparisons is not yet registered")
    assert "prints no verdict" in numbers["PrimaryReading"]
    assert numbers["HypothesisVerdict"] == (
        "the chapter does not judge the hypothesis until its primary comparisons are registered"
    )


def test_trees_below_every_baseline_run_are_named_as_evidence_against(summary_csv):
    frame = pd.read_csv(summary_csv)
    frame.loc[frame["label"] == "mlp", "test_mean"] = [900.0, 950.0, 990.0]
    numbers = macros.compute_numbers(frame, HARDWARE, SOFTWARE, FACTS, reps=50)
    assert numbers["TreesBelowBaselinesCartPoleVOne"] == (
        r"Every run of \textsf{tree/linear} and \textsf{tree/perceptron} scored below every run of the MLP "
        "(probability of improvement 0.00): on this environment these trees are evidence against the "
        "hypothesis, not for it."
    )
    assert numbers["TreesBelowBaselinesPendulumVOne"] == ""
    assert numbers["HypothesisReadingCartPoleVOne"] == prose.READINGS["against"]


def test_sanity_checks_leave_the_exploratory_counts(summary_csv):
    frame = pd.read_csv(summary_csv)
    numbers = macros.compute_numbers(frame, HARDWARE, SOFTWARE, FACTS, reps=50, sanity_checks=["CartPole-v1"])
    # every environment with MLP runs is counted as such, sanity check or not
    assert numbers["NumEnvsWithMlp"] == "1"
    assert numbers["ExploratoryReading"] == (
        "In the exploratory comparisons (1 sanity-check environment left out), against the linear policy, "
        "on 1 environment, the best tree's runs lay above its runs on 1, overlapped with them on 0 and lay "
        "below them on 0."
    )
    assert numbers["SanityChecksReading"] == (
        r"\texttt{CartPole-v1} is a sanity check of the pipeline (Section~\ref{sec:setup}): its results "
        "stand in the tables, but they are left out of these counts and of the across-environment aggregate."
    )


def test_perceptron_equals_linear_on_discrete(numbers):
    assert numbers["PerceptronSameAsLinearCartPoleVOne"] == "3"
    assert numbers["PerceptronLinearPairsCartPoleVOne"] == "3"
    assert numbers["PerceptronLinearReading"].startswith("the data bear this out")


def test_perceptron_pairs_only_runs_of_the_same_config(summary_csv):
    frame = pd.read_csv(summary_csv)
    frame.loc[(frame["label"] == "tree/perceptron") & (frame["seed"] == 0), "max_nodes"] = 31
    frame.loc[(frame["label"] == "tree/perceptron") & (frame["seed"] == 1), "test_mean"] = 1.0
    group = data.load_summary(frame)
    assert comparisons.perceptron_matches_linear(group[group["env"] == "CartPole-v1"]) == (1, 2)


def test_trees_that_never_split_are_counted_and_named(summary_csv):
    assert macros.compute_numbers(pd.read_csv(summary_csv), HARDWARE, SOFTWARE, FACTS, reps=50)[
        "SingleLeafReading"
    ] == ("Every final tree has at least one split.")
    frame = pd.read_csv(summary_csv)
    frame.loc[(frame["experiment"] == "pd_tree") & (frame["seed"] == 1), ["n_nodes", "depth"]] = [1, 0]
    numbers = macros.compute_numbers(frame, HARDWARE, SOFTWARE, FACTS, reps=50)
    assert numbers["SingleLeafPendulumVOneTreeLinear"] == "1"
    assert numbers["SingleLeafCartPoleVOneTreeLinear"] == "0"
    assert numbers["SingleLeafReading"] == (
        r"Of the 8 final trees, 1 is a single leaf (1 of 2 on \texttt{Pendulum-v1}); these trees never grew. "
        "Such a tree is its leaf's model alone, a constant, linear or perceptron policy, so on those "
        "seeds a tree variant's score is evidence about its leaf model and not about splitting."
    )
    group = data.load_summary(frame)
    pendulum = group[(group["env"] == "Pendulum-v1") & (group["label"] == "tree/linear")]
    cart = group[(group["env"] == "CartPole-v1") & (group["label"] == "tree/linear")]
    assert prose.label_sentence("P", "tree/linear", pendulum, False).endswith(
        r"; the final model of \SingleLeafPTreeLinear of its \RunsPTreeLinear runs is a single leaf, "
        "a tree that never grew."
    )
    # a run that grew 7 times but kept its generation-1 one-leaf incumbent did split, and is said so
    frame.loc[(frame["experiment"] == "pd_tree") & (frame["seed"] == 1), "growths"] = 7
    grown = macros.compute_numbers(frame, HARDWARE, SOFTWARE, FACTS, reps=50)
    assert "never grew" not in grown["SingleLeafReading"]
    assert "the tree grew, but no grown tree beat the one-leaf incumbent" in grown["SingleLeafReading"]
    pendulum = data.load_summary(frame)
    pendulum = pendulum[(pendulum["env"] == "Pendulum-v1") & (pendulum["label"] == "tree/linear")]
    text = prose.label_sentence("P", "tree/linear", pendulum, False)
    assert text.endswith("is a single leaf, kept because no grown tree beat it on the validation episodes.")
    assert "no split" not in text
    assert "SingleLeaf" not in prose.label_sentence("C", "tree/linear", cart, True)


def _six_seeds(frame: pd.DataFrame, mlp: list[float]) -> pd.DataFrame:
    """The CartPole runs with 6 seeds per label (seeds 3-5 repeat 0-2), mlp scores replaced."""
    cart = frame[frame["env"] == "CartPole-v1"]
    more = cart.assign(seed=cart["seed"] + 3)
    out = pd.concat([frame, more], ignore_index=True)
    out.loc[(out["label"] == "mlp"), "test_mean"] = mlp
    return out


def _family(**kw) -> primary.Family:
    row = {
        "name": "cartpole",
        "registered": True,
        "env": "CartPole-v1",
        "tree": "cp_tree",
        "baseline": "cp_mlp",
        "statistic": "mean",
        "alternative": "two-sided",
        "reason": "either direction would be a finding",
        "seeds": 6,
    }
    return primary.parse_family({"comparisons": [{**row, **kw}, {"name": "walker"}]})


def test_verdicts_come_from_the_registered_family_only(summary_csv):
    frame = pd.read_csv(summary_csv)
    # 6 vs 6: the smallest two-sided p is 2/924; Holm over the two listed doubles it, still far below 0.05
    six = _six_seeds(frame, [100.0, 200.0, 150.0] * 2)
    numbers = macros.compute_numbers(six, HARDWARE, SOFTWARE, FACTS, reps=50, family=_family())
    assert numbers["NumPrimary"] == "1" and numbers["NumPrimaryListed"] == "2"
    assert numbers["PrimaryReading"] == (
        r"The one pre-registered primary comparison, tested with Holm's correction over the 2 the family lists "
        r"at level 0.05 (Table~\ref{tab:primary}): "
        "on CartPole-v1 the tree scored significantly higher than its baseline."
    )
    # two-sided: the continuous control's reading, whichever way the tree differs
    assert numbers["HypothesisVerdict"] == (
        "on CartPole-v1, the continuous control where it predicts no advantage, the tree is significantly ahead, "
        "so on this task the trees' lead is not explained by a discontinuous task"
    )
    flipped = _six_seeds(frame, [900.0, 950.0, 990.0] * 2)
    against = macros.compute_numbers(flipped, HARDWARE, SOFTWARE, FACTS, reps=50, family=_family())
    assert against["HypothesisVerdict"].endswith(
        "the tree is significantly behind, which fits the hypothesis's account that a continuous model suits a continuous task"
    )
    # one-sided: a task where the hypothesis predicts the tree ahead
    directed = macros.compute_numbers(six, HARDWARE, SOFTWARE, FACTS, reps=50, family=_family(alternative="greater"))
    assert (
        directed["HypothesisVerdict"] == "the tree is significantly ahead on the task where the hypothesis predicts it"
    )
    behind = macros.compute_numbers(flipped, HARDWARE, SOFTWARE, FACTS, reps=50, family=_family(alternative="greater"))
    assert (
        behind["HypothesisVerdict"]
        == "the tree is not significantly ahead on the task where the hypothesis predicts it"
    )


def test_macro_names_are_letters_and_unique(numbers, tmp_path):
    text = (tmp_path / "numbers.tex").read_text()
    names = [line.split("}", 1)[0][len(r"\newcommand{\\") - 1 :] for line in text.splitlines()[1:]]
    assert len(names) == len(set(names)) == len(numbers)
    assert all(name.isalpha() for name in names)


# -- generated sections --------------------------------------------------------------------


def test_sections_place_figures_and_tables(summary_csv, tmp_path):
    base = tmp_path / "paper"
    figures = [
        base / "figures" / f
        for f in ("curves_CartPole-v1.pdf", "rollout_CartPole-v1.pdf", "scores_Pendulum-v1.pdf", "solved.pdf")
    ]
    tables = [base / "tables" / f for f in ("results_CartPole-v1.tex", "hyperparameters.tex", "stats.tex")]
    out = base / "generated" / "results_sections.tex"
    envs = sections.write_sections(summary_csv, out, figures, tables, base, facts=FACTS)
    text = out.read_text()
    assert envs == ["CartPole-v1", "Pendulum-v1"]
    cart, pend = text.index(r"\subsection{\texttt{CartPole-v1}}"), text.index(r"\subsection{\texttt{Pendulum-v1}}")
    assert cart < text.index("figures/curves_CartPole-v1.pdf") < text.index("figures/rollout_CartPole-v1.pdf") < pend
    assert cart < text.index(r"\input{tables/results_CartPole-v1.tex}") < pend
    assert pend < text.index("figures/scores_Pendulum-v1.pdf") < text.index("Across environments")
    assert text.index("Across environments") < text.index("figures/solved.pdf")
    assert "hyperparameters" not in text  # thesis.tex inputs it in the setup
    assert r"\PerceptronSameAsLinearCartPoleVOne{}" in text  # discrete env: the check is stated
    assert r"\PerceptronSameAsLinearPendulumVOne" not in text
    assert "no solve threshold" in text  # Pendulum has none
    assert r"\Runs" + "CartPoleVOne{} runs" in text  # a macro before a space keeps the space


# -- LaTeX ---------------------------------------------------------------------------------


@needs_latex
def test_numbers_file_compiles(numbers, tmp_path):
    doc = tmp_path / "check.tex"
    doc.write_text(
        "\\documentclass{article}\n\\input{numbers}\n\\begin{document}\n"
        + "\n".join(f"\\{name}" for name in numbers)
        + "\n\\end{document}\n"
    )
    result = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", doc.name],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout[-2000:]


def _dummy_figure(path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1], [0, 1])
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    fig.savefig(path.with_suffix(".png"))
    plt.close(fig)


@needs_latex
def test_thesis_builds_from_a_tiny_result_set(summary_csv, tmp_path):
    base = tmp_path / "paper"
    base.mkdir()
    for name in ("thesis.tex", "references.bib"):
        shutil.copy(PAPER_DIR / name, base / name)
    figures = [
        base / "figures" / f"{kind}_{env}.pdf"
        for env in ("CartPole-v1", "Pendulum-v1")
        for kind in ("curves", "rollout")
    ] + [base / "figures" / "solved.pdf"]
    for fig in figures:
        _dummy_figure(fig)
    tables = [
        base / "tables" / "results_CartPole-v1.tex",
        base / "tables" / "hyperparameters.tex",
        base / "tables" / "growth_counts.tex",
        base / "tables" / "significance.tex",
    ]
    labels = {"growth_counts": "tab:growth-counts", "significance": "tab:significance"}
    # Table bodies as tree_es.study.tables writes them: caption, label, tabular (a wide one here).
    tabular = (
        "\\begin{tabular}{"
        + "l" * 30
        + "}\\toprule "
        + " & ".join(["column"] * 30)
        + "\\\\\\bottomrule\\end{tabular}\n"
    )
    for table in tables:
        table.parent.mkdir(parents=True, exist_ok=True)
        label = labels.get(table.stem, f"tab:{table.stem}")
        table.write_text(f"\\caption{{{latex.tex_escape(table.stem)}}}\\label{{{label}}}\n{tabular}")
    # the hyperparameters are a longtable, input outside any float
    (base / "tables" / "hyperparameters.tex").write_text(
        "\\begin{longtable}{ll}\\caption{hyperparameters}\\label{tab:hyperparameters}\\\\ a & b\\end{longtable}\n"
    )
    generated = base / "generated"
    macros.write_numbers(summary_csv, generated / "numbers.tex", HARDWARE, SOFTWARE, reps=200, facts=FACTS)
    sections.write_setup(summary_csv, generated / "setup_envs.tex", facts=FACTS)
    sections.write_sections(summary_csv, generated / "results_sections.tex", figures, tables, base, facts=FACTS)
    pdf = build.build_pdf(base / "thesis.tex", base / "thesis.pdf", tmp_path / "latexmk.log")
    assert pdf.stat().st_size > 10_000
    log = (base / "build" / "thesis.log").read_text()
    assert "Undefined control sequence" not in log
    assert "There were undefined references" not in log  # tables/hyperparameters.tex has its label
    assert "Overfull \\hbox" not in log  # \FitTabular shrank the wide tables


def thesis_like_summary() -> pd.DataFrame:
    """LunarLander and the hardcore walker (env kwargs), a pooled growth ablation, an MLP."""
    rows = []
    for s, t in enumerate([210.0, 150.0, 230.0]):
        rows.append(
            _run("lander_tree", "LunarLander-v3", "tree/linear", s, t, t >= 200, 50_000.0, solve_threshold=200.0)
        )
        rows.append(
            _run(
                "lander_tree_deep",
                "LunarLander-v3",
                "tree/linear",
                s,
                t - 20,
                False,
                solve_threshold=200.0,
                init_depth=2,
            )
        )
        rows.append(_run("lander_mlp", "LunarLander-v3", "mlp", s, t - 100, False, solve_threshold=200.0))
        for label, score in (("tree/linear", -90.0 + s), ("mlp", -110.0 - s)):
            rows.append(
                _run(
                    f"hardcore_{label.replace('/', '_')}",
                    "BipedalWalker-v3",
                    label,
                    s,
                    score,
                    False,
                    env_kwargs='{"hardcore": true}',
                    solve_threshold=300.0,
                )
            )
    return pd.DataFrame(rows)


@needs_latex
def test_thesis_builds_for_the_thesis_environments(tmp_path):
    base = tmp_path / "paper"
    base.mkdir()
    for name in ("thesis.tex", "references.bib"):
        shutil.copy(PAPER_DIR / name, base / name)
    summary = tmp_path / "summary.csv"
    thesis_like_summary().to_csv(summary, index=False)
    facts = {
        "LunarLander-v3": data.EnvFacts("discrete", 8, 4),
        "BipedalWalker-v3 (hardcore=true)": data.EnvFacts("continuous", 24, 4),
    }
    table = base / "tables" / "hyperparameters.tex"
    table.parent.mkdir(parents=True)
    table.write_text("\\begin{longtable}{l}\\caption{H}\\label{tab:hyperparameters}\\\\ x\\end{longtable}\n")
    generated = base / "generated"
    numbers = macros.write_numbers(summary, generated / "numbers.tex", HARDWARE, SOFTWARE, reps=200, facts=facts)
    sections.write_setup(summary, generated / "setup_envs.tex", facts=facts)
    sections.write_sections(summary, generated / "results_sections.tex", [], [table], base, facts=facts)
    assert "ComparisonBipedalWalkerVThreeHardcore" in numbers
    text = (generated / "results_sections.tex").read_text()
    assert "(pooled over 2 experiments that vary the initial depth)" in text
    build.build_pdf(base / "thesis.tex", base / "thesis.pdf", tmp_path / "latexmk.log")
    log = (base / "build" / "thesis.log").read_text()
    assert "Undefined control sequence" not in log


def test_build_names_the_packages_when_latex_is_missing(tmp_path, monkeypatch):
    monkeypatch.setattr(build.shutil, "which", lambda tool: None)
    with pytest.raises(
        build.LatexMissing, match="apt-get install -y --no-install-recommends latexmk texlive-latex-recommended"
    ):
        build.build_pdf(tmp_path / "thesis.tex")


def hand_curves() -> pd.DataFrame:
    """Pendulum's curves.csv rows: tree/linear still climbing at the end, linear flat from 40 steps."""
    rows = []
    runs = {
        ("pd_tree", "tree/linear", 0): ([20, 60, 80, 100], [-1000.0, -600.0, -400.0, -200.0]),
        ("pd_tree", "tree/linear", 1): ([20, 60, 80, 100], [-1000.0, -700.0, -500.0, -300.0]),
        ("pd_lin", "linear", 0): ([20, 40], [-1300.0, -1200.0]),
        ("pd_lin", "linear", 1): ([20, 40], [-1300.0, -1200.0]),
    }
    for (experiment, label, seed), (x, y) in runs.items():
        for steps, value in zip(x, y):
            rows.append(
                dict(
                    experiment=experiment,
                    env="Pendulum-v1",
                    slug="Pendulum-v1",
                    label=label,
                    seed=seed,
                    role="model",
                    train_val_env_steps=steps,
                    incumbent_val=value,
                )
            )
    return pd.DataFrame(rows)


RISING_SENTENCE = (
    r"At the end of the budget, the validation curve of \textsf{tree/linear} was still rising (IQM +200.0 "
    r"in return over the last fifth of the 120\,001 environment steps, after +200.0 over the fifth before), "
    r"and that of \textsf{linear} had flattened (IQM 0.0 in return over the last fifth of the 120\,001 "
    r"environment steps); a larger budget might still raise the scores of \textsf{tree/linear}."
)


def test_the_chapter_says_which_curves_were_still_rising(summary_csv, tmp_path):
    curves_csv = tmp_path / "curves.csv"
    hand_curves().to_csv(curves_csv, index=False)
    out = tmp_path / "numbers.tex"
    m = macros.write_numbers(summary_csv, out, HARDWARE, SOFTWARE, reps=50, facts=FACTS, curves_csv=curves_csv)
    # at 60, 80 and 100 steps tree/linear's runs hold -600/-700, -400/-500, -200/-300: IQM -650, -450, -250
    assert m["CurveGainLastFifthPendulumVOneTreeLinear"] == "+200.0"
    assert m["CurveGainFifthBeforePendulumVOneTreeLinear"] == "+200.0"
    assert m["CurveStatePendulumVOneTreeLinear"] == "still rising"
    assert (m["CurveGainLastFifthPendulumVOneLinear"], m["CurveStatePendulumVOneLinear"]) == ("0.0", "flattened")
    assert m["CurvesAtEndPendulumVOne"] == RISING_SENTENCE
    assert m["CurvesAtEndCartPoleVOne"] == ""  # no curves of it in the file
    assert "\\newcommand{\\CurvesAtEndPendulumVOne}{At the end of the budget" in out.read_text()
    sections_tex = tmp_path / "sections.tex"
    sections.write_sections(summary_csv, sections_tex, [], [], tmp_path, facts=FACTS)
    text = sections_tex.read_text()
    assert r"\CurvesAtEndPendulumVOne" in text and r"\CurvesAtEndCartPoleVOne" in text
    assert r"A run took a median of \MedianEnvStepsPendulumVOne{} environment steps, training and validation" in text


def test_curves_at_end_words_follow_the_data():
    assert growth_prose.curves_at_end([]) == ""
    both = growth_prose.curves_at_end([("tree/linear", "+12.5", "+20.0", "rising"), ("mlp", "+3.0", "+4.0", "rising")])
    assert both == (
        r"At the end of the budget, the validation curves of \textsf{tree/linear} and \textsf{mlp} were still "
        r"rising (IQM +12.5 and +3.0 in return over the last fifth of the environment steps, after +20.0 and "
        r"+4.0 over the fifth before); a larger budget might still raise their scores."
    )
    flat = growth_prose.curves_at_end([("mlp", "0.0", "+1.0", "flat")], "2.00 million")
    assert flat == (
        r"At the end of the budget, the validation curve of \textsf{mlp} had flattened (IQM 0.0 in return over "
        r"the last fifth of the 2.00 million environment steps)."
    )


def test_a_curve_that_stopped_on_solving_is_never_still_rising(summary_csv, tmp_path):
    # Acrobot's case: every run stopped on solving long before its budget ran out
    frame = pd.read_csv(summary_csv).assign(stop_reason="max_env_steps")
    frame.loc[frame["experiment"] == "pd_tree", "stop_reason"] = "solved"
    curves_csv = tmp_path / "curves.csv"
    hand_curves().to_csv(curves_csv, index=False)
    m = macros.compute_numbers(frame, HARDWARE, SOFTWARE, FACTS, reps=50, curves=pd.read_csv(curves_csv))
    assert m["CurveStatePendulumVOneTreeLinear"] == "stopped on solving"
    assert "still rising" not in m["CurvesAtEndPendulumVOne"]
    assert m["CurvesAtEndPendulumVOne"].endswith(
        r"Every run of \textsf{tree/linear} stopped as soon as it solved the task, so its curve ends there and "
        "says nothing about the rest of the budget."
    )


def test_the_setup_states_the_validation_steps_beside_the_budget(summary_csv, tmp_path):
    out = tmp_path / "setup.tex"
    sections.write_setup(summary_csv, out, facts=FACTS)
    assert (
        r"a budget of \BudgetCartPoleVOne{} training environment steps per run, validation taking a median of "
        r"\MedianValEnvStepsCartPoleVOne{} more" in out.read_text()
    )


def test_every_macro_thesis_tex_uses_is_written(numbers):
    """No LaTeX needed: every env-independent macro of thesis.tex is in numbers.tex or defined there."""
    import re

    text = (PAPER_DIR / "thesis.tex").read_text()
    used = set(re.findall(r"\\([A-Z][A-Za-z]*)", text))
    defined = set(re.findall(r"\\(?:newcommand|newsavebox|let)\{?\\([A-Za-z]+)", text))
    env_specific = {m for m in used if re.search(r"V(One|Two|Three|Four|Five)", m)}  # behind \ifdefined
    assert used - defined - env_specific - set(numbers) == set()


def test_config_choices_are_said_in_words_with_no_empty_list():
    frame = data.load_summary(hand_summary().assign(obs_scaling="running", stagnation="validation"))
    assert macros.config_macros(frame)["ObsScaling"] == (
        "Observations reach the models standardized by the running mean and standard deviation of the "
        "training observations, folded into the saved weights."
    )
    frame.loc[frame["env"] == "Pendulum-v1", ["obs_scaling", "stagnation"]] = ["none", "train"]
    m = macros.config_macros(frame)
    assert m["ObsScaling"] == (
        r"Observations reach the models standardized by the running mean and standard deviation of the "
        r"training observations, folded into the saved weights on \texttt{CartPole-v1}; as the environment "
        r"returns them, unscaled on \texttt{Pendulum-v1}."
    )
    assert m["StagnationSignal"] == (
        r"the validation score on the fixed validation episodes (on \texttt{CartPole-v1}), or the best training "
        r"score (on \texttt{Pendulum-v1})"
    )
    for text in m.values():
        assert " , " not in text and "in ," not in text and "()" not in text
        assert "stagnation =" not in text and "obs\\_scaling" not in text


def test_popsize_zero_is_named_apart_from_the_numbers():
    frame = pd.DataFrame({"popsize": [0, 40, 40]})
    text = setup_prose.config_phrase(frame, "popsize", "int")
    assert text == r"pycma's default (\(4 + \lfloor 3 \ln n \rfloor\) for \(n\) weights) or 40"
    assert "default to" not in text  # the old "a population of pycma's default to 40"
    assert setup_prose.config_phrase(pd.DataFrame({"popsize": [8, 16]}), "popsize", "int") == "8 to 16"


def test_the_setup_names_the_machines_the_runs_trained_on(tmp_path):
    from tree_es.records import record_digest
    from tree_es.study.paper.data import runs_setup

    paths = []
    for i, (cpu, py) in enumerate([("CPU A", "3.11.7"), ("CPU A", "3.11.7"), ("CPU B", "3.13.0")]):
        folder = tmp_path / f"run{i}"
        folder.mkdir()
        record = {
            "machine": {"host": f"node{i}", "cpu": cpu, "cores": 8, "memory_gib": 31.6, "os": "Linux 6"},
            "versions": {"python": py, "numpy": "2.4.6", "gymnasium": "1.4.0", "cma": "4.6.0", "tree-es": "0.1.0"},
        }
        (folder / "run.json").write_text(json.dumps({**record, "digest": record_digest(record)}))
        paths.append(str(folder))
    hardware, software = runs_setup(pd.DataFrame({"path": paths}))
    assert hardware == {
        "cores": "8",
        "cpu": "CPU A on 2 of 3 runs; the others on CPU B (1)",
        "memory_gib": "32",
        "os": "Linux 6",
    }
    assert software["python"] == "3.11.7, 3.13.0" and software["cma"] == "4.6.0"
    assert runs_setup(pd.DataFrame({"path": [str(tmp_path / "nowhere")]})) is None


def _signed_record(folder, record: dict) -> None:
    """A run.json as records writes it: with the digest of its own fields (and no files listed)."""
    from tree_es.records import json_text, record_digest

    folder.mkdir()
    record = {**record, "files": {}}
    (folder / "run.json").write_text(json_text({**record, "digest": record_digest(record)}))


def test_the_machines_are_those_of_the_reported_runs_only(summary_csv, tmp_path):
    frame = pd.read_csv(summary_csv)
    paths = []
    for i in range(len(frame)):
        folder = tmp_path / f"run{i}"
        _signed_record(folder, {"machine": {"cpu": "AMD EPYC", "cores": 2}, "versions": {}})
        paths.append(str(folder))
    frame["path"], frame["role"] = paths, "model"
    variant = tmp_path / "variant"
    _signed_record(variant, {"machine": {"cpu": "Other CPU", "cores": 8}, "versions": {}})
    grown = frame.iloc[[0]].assign(experiment="cp_growth", role="growth", path=str(variant))
    m = macros.compute_numbers(pd.concat([frame, grown], ignore_index=True), software=SOFTWARE, facts=FACTS, reps=20)
    assert m["HardwareCpu"] == "AMD EPYC" and m["HardwareCores"] == "2"  # the growth variant's machine is not counted


def test_the_hardcore_paragraph_prints_whenever_hardcore_ran():
    """Each environment paragraph of the discussion has its own \\ifdefined guard: the hardcore
    paragraph is never the \\else of Pendulum's."""
    text = (PAPER_DIR / "thesis.tex").read_text()
    discussion = text[text.index(r"\section{Discussion}") :]
    for name in ("BipedalWalkerHardcoreVThree", "BipedalWalkerVThreeHardcore"):
        call = discussion.index(rf"\HardcoreParagraph{{{name}}}")
        guard = discussion.rindex(r"\ifdefined", 0, call)
        assert discussion[guard:call].strip() == rf"\ifdefined\Comparison{name}"
    assert r"\else" not in discussion[: discussion.index(r"\bibliographystyle")]
    assert r"TreesBelowBaselines#1" in text  # the paragraph states the evidence against the hypothesis


def test_the_setup_names_the_demonstration_runs_and_only_when_some_runs_are_shipped():
    text = prose.demo_reading("config/experiments.tsv", ["cartpole_mlp", "lander_linear"], 6)
    assert text == (
        r"The runs of \texttt{cartpole\_mlp} and \texttt{lander\_linear} were trained by the configuration "
        r"that built this chapter, as a demonstration of the pipeline (\texttt{config/experiments.tsv}); "
        "they are exploratory. Every other run was trained once for this chapter and ships with the project."
    )
    assert prose.demo_reading("config/study.tsv", ["a", "b"], 2) == ""  # it trained every reported row
    assert prose.demo_reading("config/experiments.tsv", [], 6) == ""


def test_a_walkers_section_counts_what_its_test_episodes_did():
    runs = pd.DataFrame(
        [
            {
                "label": "tree/linear",
                "test_mean": 250.0,
                "test_fall": 10,
                "test_finish": 90,
                "test_walk": 0,
                "test_stand": 0,
                "incumbent_generation": 300,
            },
            {
                "label": "tree/linear",
                "test_mean": -20.0,
                "test_fall": 0,
                "test_finish": 0,
                "test_walk": 0,
                "test_stand": 100,
                "incumbent_generation": 1,
            },
            {
                "label": "linear",
                "test_mean": 20.0,
                "test_fall": 40,
                "test_finish": 0,
                "test_walk": 60,
                "test_stand": 0,
                "incumbent_generation": 80,
            },
        ]
    )
    assert prose.outcomes_sentence(runs) == (
        r"Summed over each model's runs, the test episodes went as follows: \textsf{tree/linear} finished 90, "
        "walked 0, stood 100 and fell 10 of 200 (1 of 2 runs walk; 1 kept generation 1's model); "
        r"\textsf{linear} finished 0, walked 60, stood 0 and fell 40 of 100 (1 of 1 runs walk). A run walks "
        "when its test mean is above 0 and at least half of its episodes finish or walk past a tenth of the course."
    )
    assert prose.outcomes_sentence(runs.drop(columns="test_walk")) == ""  # not a watched env
    assert prose.has_outcomes(runs) and not prose.has_outcomes(
        runs.assign(test_fall=None, test_finish=None, test_walk=None, test_stand=None)
    )
