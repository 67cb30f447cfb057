"""The pre-registered primary family (tree_es.study.primary) and its power (tree_es.study.power)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tree_es.study import power, primary
from tree_es.study.significance import Verdict

ROOT = Path(__file__).resolve().parents[1]


def _registered(**kw) -> dict:
    row = {
        "name": "lander",
        "registered": True,
        "env": "LunarLander-v3",
        "tree": "t",
        "baseline": "b",
        "statistic": "mean",
        "alternative": "greater",
        "reason": "the hypothesis predicts the tree ahead",
        "seeds": 5,
    }
    return {**row, **kw}


def _runs(experiment: str, scores, solved=None, env: str = "LunarLander-v3") -> list[dict]:
    solved = solved if solved is not None else [False] * len(scores)
    return [
        {"env": env, "experiment": experiment, "seed": 100 + i, "test_mean": x, "solved": s}
        for i, (x, s) in enumerate(zip(scores, solved))
    ]


# ---- the file and its schema ----------------------------------------------------------------
def test_the_shipped_file_lists_the_four_tasks_and_registers_those_decided():
    # docs/decisions.md, "LunarLander and Pendulum: the primary arms and their seeds"
    family = primary.load_family(ROOT / "config" / "primary.yaml")
    assert family.alpha == 0.05
    assert [c.name for c in family.comparisons] == ["lander", "walker", "hardcore", "pendulum"]
    decided = {c.name: (c.tree, c.baseline, c.statistic, c.alternative, c.seeds) for c in family.registered}
    assert decided == {
        "lander": ("study_lander_tree_linear", "study_lander_mlp", "mean", "greater", 10),
        "pendulum": ("study_pendulum_tree_perceptron", "study_pendulum_linear", "mean", "two-sided", 10),
    }
    # with the registered seeds each test can pass Holm's first level of four
    for comparison in family.registered:
        assert primary.min_p(comparison, 10, 10) < 0.05 / 4


def test_no_file_is_an_empty_family(tmp_path):
    assert primary.load_family(tmp_path / "absent.yaml") == primary.Family()
    assert primary.load_family(None).registered == ()


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"alpha": 0.05, "comparisons": [_registered(statistic="median")]}, "statistic: 'median' is not one of mean"),
        ({"comparisons": [_registered(alternative="up")]}, "alternative: 'up' is not one of greater, less"),
        ({"comparisons": [_registered(seeds=1)]}, "seeds: must be an integer of at least 2"),
        ({"comparisons": [_registered(colour="red")]}, "colour: unknown key; allowed: name, registered"),
        ({"comparisons": [_registered(reason=None)]}, "reason: required once registered"),
        ({"comparisons": [_registered(registered="yes")]}, "registered: must be true or false"),
        ({"comparisons": [_registered(test="chi2", statistic="solved")]}, "test: 'chi2' is not one of fisher"),
        ({"alpha": 1.5}, "alpha: must be a number in (0, 1)"),
        ({"level": 0.05}, "level: unknown key; allowed: alpha, comparisons"),
        ({"comparisons": [_registered(), _registered()]}, "'lander' is used twice"),
    ],
)
def test_a_bad_file_names_the_key_and_what_it_allows(raw, message):
    with pytest.raises(primary.FamilyError, match=message.replace("(", r"\(").replace(")", r"\)")):
        primary.parse_family(raw)


def test_an_unregistered_comparison_needs_only_its_name():
    family = primary.parse_family({"comparisons": [{"name": "walker", "registered": False}]})
    assert family.comparisons[0].name == "walker" and family.registered == ()


# ---- the tests of the family ----------------------------------------------------------------
def test_holm_runs_over_the_listed_comparisons_with_the_unregistered_at_p_1():
    family = primary.parse_family(
        {
            "comparisons": [
                _registered(),
                _registered(name="walker", env="BipedalWalker-v3", tree="wt", baseline="wb"),
                {"name": "pendulum", "registered": False},
            ]
        }
    )
    summary = pd.DataFrame(
        _runs("t", [10, 11, 12, 13, 14])
        + _runs("b", [1, 2, 3, 4, 5])
        + _runs("wt", [1, 3, 5, 7, 9], env="BipedalWalker-v3")
        + _runs("wb", [2, 4, 6, 8, 10], env="BipedalWalker-v3")
    )
    tests = primary.family_tests(summary, family)
    assert list(tests.columns) == primary.COLUMNS
    assert tests["name"].tolist() == ["lander", "walker"]  # pendulum is not tested
    assert tests["p"].iloc[0] == pytest.approx(1 / 252)
    # Holm over the three listed (pendulum, not yet registered, as p = 1), not over every pair
    assert tests["p_holm"].iloc[0] == pytest.approx(3 / 252)
    assert tests["min_p"].tolist() == pytest.approx([1 / 252, 1 / 252])
    assert tests["min_p_holm"].tolist() == pytest.approx([3 / 252, 3 / 252])
    assert tests["verdict"].tolist() == [Verdict.AHEAD, Verdict.NOT_SIGNIFICANT]


def test_three_seeds_cannot_reach_holm_and_the_verdict_says_so():
    family = primary.parse_family({"comparisons": [_registered(seeds=3, alternative="two-sided")]})
    summary = pd.DataFrame(_runs("t", [10, 11, 12]) + _runs("b", [1, 2, 3]))
    tests = primary.family_tests(summary, family)
    assert tests["min_p"].iloc[0] == pytest.approx(0.1) and tests["verdict"].iloc[0] is Verdict.UNREACHABLE


def test_the_count_statistic_uses_fishers_exact_test():
    family = primary.parse_family({"comparisons": [_registered(statistic="solved")]})
    summary = pd.DataFrame(_runs("t", [1.0] * 5, [True] * 5) + _runs("b", [0.0] * 5, [False] * 5))
    tests = primary.family_tests(summary, family)
    # every tree run solved, no baseline run: the hypergeometric tail 1 / C(10, 5)
    assert tests["estimate_tree"].iloc[0] == 5 and tests["estimate_baseline"].iloc[0] == 0
    assert tests["p"].iloc[0] == pytest.approx(1 / 252)
    assert tests["min_p"].iloc[0] == pytest.approx(1 / 252)
    assert tests["verdict"].iloc[0] is Verdict.AHEAD


def test_a_run_walks_as_pre_registered():
    # docs/decisions.md, "The count fallback": test mean above 0 and at least half of the test
    # episodes finishing or walking past a tenth of the course
    runs = pd.DataFrame(
        [
            {"test_mean": 250.0, "test_fall": 10, "test_finish": 90, "test_walk": 0, "test_stand": 0},
            {"test_mean": 20.0, "test_fall": 50, "test_finish": 0, "test_walk": 50, "test_stand": 0},  # half
            {"test_mean": 20.0, "test_fall": 51, "test_finish": 0, "test_walk": 49, "test_stand": 0},
            {"test_mean": -5.0, "test_fall": 0, "test_finish": 0, "test_walk": 100, "test_stand": 0},  # slow
            {"test_mean": -20.0, "test_fall": 0, "test_finish": 0, "test_walk": 0, "test_stand": 100},
        ]
    )
    assert primary.successes(runs, "walks").tolist() == [True, True, False, False, False]
    with pytest.raises(KeyError, match="test_finish"):
        primary.successes(runs.drop(columns="test_finish"), "walks")


def test_smallest_count_p_by_hand():
    assert primary.min_count_p(3, 3, "greater") == pytest.approx(1 / 20)
    assert primary.min_count_p(5, 5, "two-sided") == pytest.approx(2 / 252)
    assert primary.count_p(2, 4, 2, 4, "two-sided") == pytest.approx(1.0)
    assert primary.min_count_p(5, 5, "greater", "barnard") < primary.min_count_p(5, 5, "greater")


def test_nothing_registered_gives_an_empty_table():
    tests = primary.family_tests(pd.DataFrame(_runs("t", [1.0])), primary.Family())
    assert tests.empty and list(tests.columns) == primary.COLUMNS


def test_seed_shortfalls_name_the_arm():
    family = primary.parse_family({"comparisons": [_registered(seeds=5)]})
    summary = pd.DataFrame(_runs("t", [1, 2, 3, 4, 5]) + _runs("b", [1, 2, 3]))
    assert primary.seed_shortfalls(summary, family) == ["lander: b on LunarLander-v3 has 3 runs, 5 pre-registered"]
    assert primary.planned_shortfalls({"t": 5, "b": 5}, family) == []
    assert primary.planned_shortfalls({"t": 5}, family) == ["lander: experiment b is in no experiments table"]


# ---- power ------------------------------------------------------------------------------------
def test_power_is_zero_when_the_seeds_cannot_reach_the_level():
    # 3 vs 3 two-sided: the smallest p is 0.1 > 0.05, whatever the effect
    a, b = power.normal_samples(100.0)
    result = power.permutation_power(a, b, 3, 3, 0.05, "two-sided")
    assert result == power.Power(0.0, 0.0, 0)


def test_power_is_one_for_separated_pilots_that_can_reach_the_level():
    # every tree score above every baseline score: each study's p is its smallest, 1/252
    result = power.permutation_power([10.0, 11.0, 12.0], [0.0, 1.0, 2.0], 5, 5, 0.05, studies=50)
    assert result.power == 1.0 and result.studies == 50
    assert power.permutation_power([10.0], [0.0], 5, 5, 1 / 300, studies=10).power == 0.0  # 1/252 > 1/300


def test_power_under_no_effect_is_at_most_the_level():
    a, b = power.normal_samples(0.0, seed=1)
    result = power.permutation_power(a, b, 5, 5, 0.05, studies=400, seed=2)
    assert result.power <= 0.05 + 3 * result.se


def test_power_with_random_splits_estimates_the_exact_tests_power():
    # the same simulated studies tested by 5,000 random splits instead of all 184,756 (10 vs 10):
    # the two power estimates differ only where a study's p lies near the level
    a, b = power.normal_samples(1.5, seed=3)
    exact = power.permutation_power(a, b, 10, 10, 0.0125, studies=60, seed=4)
    drawn = power.permutation_power(a, b, 10, 10, 0.0125, studies=60, seed=4, max_exact=0, draws=5000)
    assert drawn.studies == exact.studies == 60 and abs(drawn.power - exact.power) <= 3 / 60


def test_count_power_by_hand():
    assert power.count_power(1.0, 0.0, 5, 5).power == pytest.approx(1.0)
    assert power.count_power(1.0, 0.0, 3, 3, 0.05, "two-sided").power == 0.0  # smallest p 0.1
    # p_a = p_b: the exact test keeps its level
    assert power.count_power(0.5, 0.5, 10, 10).power <= 0.05
    # 5 vs 5, one-sided Fisher at 0.05 rejects only the outcomes (tree successes, baseline
    # successes) 5/0 (p = 1/252), 5/1 and 4/0 (5/210 each); 5/2, 4/1, 3/0 give 0.083 to 0.103
    p_a, p_b = 0.9, 0.1
    a5, a4 = p_a**5, 5 * p_a**4 * (1 - p_a)
    b0, b1 = (1 - p_b) ** 5, 5 * p_b * (1 - p_b) ** 4
    by_hand = a5 * (b0 + b1) + a4 * b0
    assert power.count_power(p_a, p_b, 5, 5).power == pytest.approx(by_hand)


def test_holm_level():
    assert power.holm_level(4) == pytest.approx(0.0125)
    with pytest.raises(ValueError):
        power.holm_level(0)
    assert math.isclose(power.holm_level(1, 0.01), 0.01)
    assert np.isfinite(power.holm_level(26))
