"""tree_es.study.table_registry: one writer per table kind, each file equal to the one
tree_es.study.tables.write_tables writes; a per-environment table from its env's aggregates
equal to the same table from every run's (what lets a new row redraw only its own env)."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_aggregate import ROOT, write_fake_run

from tree_es.experiments import load_experiments
from tree_es.study import tables
from tree_es.study.aggregate import write_aggregates
from tree_es.study.table_registry import TABLES, TableData, TableOptions, write_table

SOURCE = "config/experiments_test.tsv"
OPTIONS = TableOptions(reps=50, alpha=0.1, seed=3, sanity_checks=("Pendulum-v1",))
PRIMARY = ROOT / "config/primary.yaml"


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    """CartPole tree/linear (2 seeds and a missing one) and mlp; Pendulum linear, tree/linear and a
    growth variant of it; summary, curves and missing of every run and of each env."""
    root = tmp_path_factory.mktemp("registry")
    runs = [
        ("tl", 0, "CartPole-v1", "model", dict(test=(500.0, 490.0), steps_to_solve=1000)),
        ("tl", 1, "CartPole-v1", "model", dict(test=(300.0, 310.0), nodes=(1, 3, 7))),
        ("mlp", 0, "CartPole-v1", "model", dict(model="mlp", test=(100.0, 120.0))),
        ("mlp", 1, "CartPole-v1", "model", dict(model="mlp", test=(140.0, 160.0))),
        ("pl", 0, "Pendulum-v1", "model", dict(model="linear", test=(-300.0, -100.0), threshold=-200.0)),
        ("pt", 0, "Pendulum-v1", "model", dict(test=(-150.0, -170.0), threshold=-200.0, nodes=(1, 1, 3))),
        ("pg", 0, "Pendulum-v1", "growth", dict(test=(-250.0, -190.0), threshold=-200.0, nodes=(1, 3, 3))),
    ]
    expected = []
    for exp, seed, env, role, kw in runs:
        folder = root / "runs" / exp / f"seed{seed}"
        made = write_fake_run(folder, env=env, seed=seed, **kw)
        label = made["label"]
        expected.append(
            {"experiment": exp, "seed": seed, "slug": env, "label": label, "role": role, "path": str(folder)}
        )
    expected.append(
        {
            "experiment": "tl",
            "seed": 2,
            "slug": "CartPole-v1",
            "label": "tree/linear",
            "path": str(root / "runs/tl/seed2"),
        }
    )
    write_aggregates(expected, root / "summary.csv", root / "curves.csv", root / "missing.csv")
    for slug in ("CartPole-v1", "Pendulum-v1"):
        env = root / "envs" / slug
        mine = [r for r in expected if r["slug"] == slug]
        write_aggregates(mine, env / "summary.csv", env / "curves.csv", env / "missing.csv")
    (root / "random_policy.csv").write_text(
        "slug,env,env_kwargs,episodes,seed,random_mean,random_std\n"
        "CartPole-v1,CartPole-v1,{},20,0,22.0,10.0\nPendulum-v1,Pendulum-v1,{},20,0,-1200.0,300.0\n"
    )
    return root


def test_every_kind_writes_what_write_tables_writes(results, tmp_path):
    experiments = load_experiments(ROOT / SOURCE, check_envs=False)
    old = tmp_path / "old"
    outputs = {k: old / f"{k}.tex" for k in tables.TABLES}
    outputs["markdown"] = old / "summary.md"
    slugs = ("CartPole-v1", "Pendulum-v1")
    tables.write_tables(
        results / "summary.csv",
        results / "missing.csv",
        experiments,
        SOURCE,
        outputs,
        {s: old / f"results_{s}.tex" for s in slugs},
        growth_tables={"Pendulum-v1": old / "growth_Pendulum-v1.tex"},
        reps=OPTIONS.reps,
        alpha=OPTIONS.alpha,
        seed=OPTIONS.seed,
        primary_yaml=PRIMARY,
        anchors_csv=results / "random_policy.csv",
        sanity_checks=OPTIONS.sanity_checks,
    )
    across = TableData(
        results / "summary.csv", results / "missing.csv", experiments, SOURCE, PRIMARY, results / "random_policy.csv"
    )
    written = 0
    for kind in TABLES.values():
        for slug in slugs if kind.per_env else [None]:
            if kind.needs == "growth" and slug != "Pendulum-v1":
                continue
            env = results / "envs" / str(slug)
            data = TableData(env / "summary.csv", env / "missing.csv") if kind.per_env else across
            new = tmp_path / "new" / kind.file(slug)
            text = write_table(kind.name, new, data, slug, OPTIONS)
            name = Path(kind.file(slug)).name
            want = (old / (f"{kind.name}.tex" if kind.name in tables.TABLES else name)).read_text()
            assert new.read_text() == text == want, kind.file(slug)
            written += 1
    assert written == 2 + 1 + len(tables.TABLES) + 1  # results per env, growth of Pendulum, across, markdown
    assert "tl/seed2" in (tmp_path / "new/paper/tables/results_CartPole-v1.tex").read_text()
    assert "Sanity checks left out" in (tmp_path / "new/paper/tables/aggregate.tex").read_text()


def test_kinds_and_their_files():
    assert [k for k, kind in TABLES.items() if kind.per_env] == ["results_env", "growth_env"]
    assert set(TABLES) - {"results_env", "growth_env", "markdown"} == set(tables.TABLES)
    assert TABLES["results_env"].file("Acrobot-v1") == "paper/tables/results_Acrobot-v1.tex"
    assert TABLES["markdown"].file() == "results/summary.md" and TABLES["markdown"].stem == "summary"
    assert [k for k, kind in TABLES.items() if kind.experiments] == ["hyperparameters"]
    assert [k for k, kind in TABLES.items() if kind.primary] == ["primary"]
    assert [k for k, kind in TABLES.items() if kind.anchors] == ["aggregate"]
    with pytest.raises(ValueError, match="unknown table kind 'colour'; known: results_env, "):
        write_table("colour", "x.tex", TableData())
