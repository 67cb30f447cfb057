"""Settings are chosen on tuning seeds, results reported on others (issue 13, docs/decisions.md "Seeds")."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tree_es.experiments import FIRST_SEED, TUNING_SEEDS, load_experiments
from tree_es.study.primary import planned_shortfalls

ROOT = Path(__file__).resolve().parents[1]
REPORTED = sorted((ROOT / "config").glob("*.tsv"))


def test_the_shipped_tables_are_found() -> None:
    names = {p.name for p in REPORTED}
    assert {"experiments.tsv", "experiments_thesis.tsv", "walker.tsv"} <= names


@pytest.mark.parametrize("path", REPORTED, ids=lambda p: p.name)
def test_no_reported_seed_is_a_tuning_seed(path: Path) -> None:
    seeds = [seed for e in load_experiments(path, check_envs=False) for _, seed in e.runs()]
    inside = sorted({s for s in seeds if s >= TUNING_SEEDS or s < FIRST_SEED})
    assert not inside, f"{path.name} reports seeds {inside[:5]}, outside {FIRST_SEED}..{TUNING_SEEDS - 1}"


def test_the_default_of_first_seed_is_a_reported_seed(tmp_path: Path) -> None:
    table = tmp_path / "t.tsv"
    table.write_text("experiment\tenv\tmodel\tseeds\nx\tCartPole-v1\tlinear\t2\n")
    assert load_experiments(table, check_envs=False)[0].runs() == [("x", FIRST_SEED), ("x", FIRST_SEED + 1)]


def test_every_measured_decision_names_its_seeds() -> None:
    text = (ROOT / "docs" / "decisions.md").read_text()
    sections = re.split(r"^## ", text, flags=re.M)[1:]
    with_tables = [s for s in sections if re.search(r"^\|.*\|\s*$", s, flags=re.M)]
    assert with_tables
    for section in with_tables:
        title = section.splitlines()[0]
        assert re.search(r"seeds? \d", section), f"decision {title!r} has a table but names no seeds"


TUNING_TABLES = sorted((ROOT / "config" / "tuning").glob("*.tsv"))


def test_the_tuning_tables_are_found() -> None:
    assert "lander_baselines.tsv" in {p.name for p in TUNING_TABLES}


@pytest.mark.parametrize("path", TUNING_TABLES, ids=lambda p: p.name)
def test_tuning_tables_use_tuning_seeds_only(path: Path) -> None:
    seeds = [seed for e in load_experiments(path, check_envs=False) for _, seed in e.runs()]
    outside = sorted({s for s in seeds if s < TUNING_SEEDS})
    assert seeds and not outside, f"{path.name} tunes on seeds {outside[:5]}, below the tuning range {TUNING_SEEDS}"


def _planned_seeds() -> dict[str, int]:
    return {e.name: len(e.runs()) for path in REPORTED for e in load_experiments(path, check_envs=False)}


def test_every_primary_arm_plans_and_reports_its_preregistered_seeds() -> None:
    from tree_es.study.primary import load_family

    family = load_family(ROOT / "config" / "primary.yaml")
    short = planned_shortfalls(_planned_seeds(), family)
    for c in family.registered:
        for arm in (str(c.tree), str(c.baseline)):
            runs = sorted((ROOT / "results" / "runs" / arm).glob("seed*/run.json"))
            if runs and c.seeds is not None and len(runs) < c.seeds:
                short.append(f"{c.name}: {arm} reports {len(runs)} runs, {c.seeds} pre-registered")
    assert not short, "; ".join(short)


def test_a_primary_arm_with_fewer_seeds_than_registered_fails() -> None:
    from tree_es.study.primary import parse_family

    family = parse_family(
        {
            "comparisons": [
                {
                    "name": "walker",
                    "registered": True,
                    "env": "BipedalWalker-v3",
                    "tree": "walker_tree_linear",
                    "baseline": "walker_mlp",
                    "statistic": "mean",
                    "alternative": "greater",
                    "reason": "the hypothesis predicts the tree ahead",
                    "seeds": 10,
                }
            ]
        }
    )
    short = planned_shortfalls(_planned_seeds(), family)
    assert short == [
        "walker: walker_tree_linear runs 5 seeds, 10 pre-registered",
        "walker: walker_mlp runs 5 seeds, 10 pre-registered",
    ]
