"""The experiments table (tree_es.experiments): rows to TrainConfigs, one message per problem,
and the files generated from TrainConfig (row schema, config/README.md) kept current."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from tree_es.config import ConfigError, TrainConfig
from tree_es.experiments import FIRST_SEED, load_experiments, stale_runs
from tree_es.records import record_digest

ROOT = Path(__file__).resolve().parents[1]


HEADER = "experiment\tenv\tenv_kwargs\tmodel\tleaf\tseeds\tpopsize\tmax_env_steps"


def _table(tmp_path: Path, *rows: str, header: str = HEADER) -> Path:
    path = tmp_path / "table.tsv"
    path.write_text("\n".join(["# a comment", header, *rows]) + "\n")
    return path


def test_table_rows_become_trainconfigs_with_schema_defaults(tmp_path):
    path = _table(
        tmp_path,
        "a\tCartPole-v1\t\ttree\tperceptron\t2\t8\t1e5",
        'b\tBipedalWalker-v3\t{"hardcore": true}\tlinear\t\t3\t\t2000',
    )
    a, b = load_experiments(path)
    assert (a.name, a.seeds, a.line, a.label, a.slug) == ("a", 2, 3, "tree/perceptron", "CartPole-v1")
    assert a.config == TrainConfig(env="CartPole-v1", leaf="perceptron", popsize=8, max_env_steps=100_000)
    assert a.config.patience == TrainConfig().patience  # an absent column takes TrainConfig's default
    assert a.run_config(1).seed == 1 and a.runs() == [("a", FIRST_SEED), ("a", FIRST_SEED + 1)]
    assert b.config.env_kwargs == {"hardcore": True} and b.label == "linear"
    assert b.slug == "BipedalWalker-v3_hardcore-true" and b.config.popsize == 0


BROKEN = [
    ("env", "a\tCartPol-v1\t\ttree\tlinear\t2\t8\t1000", "column env", "did you mean CartPole-v1"),
    ("leaf", "a\tCartPole-v1\t\ttree\tcubic\t2\t8\t1000", "column leaf", "one of constant, linear, perceptron"),
    ("model", "a\tCartPole-v1\t\tforest\tlinear\t2\t8\t1000", "column model", "one of tree, linear, mlp"),
    (
        "popsize",
        "a\tCartPole-v1\t\ttree\tlinear\t2\t-5\t1000",
        "column popsize",
        "0 (pycma's default) or an integer >= 2",
    ),
    (
        "popsize1",
        "a\tCartPole-v1\t\ttree\tlinear\t2\t1\t1000",
        "column popsize",
        "'1' is not allowed; expected 0 (pycma's default) or an integer >= 2",
    ),
    ("json", "a\tCartPole-v1\t{hardcore}\ttree\tlinear\t2\t8\t1000", "column env_kwargs", "not valid JSON"),
    ("kwarg", 'a\tCartPole-v1\t{"bogus": 1}\ttree\tlinear\t2\t8\t1000', "column env_kwargs", "does not accept"),
    ("steps", "a\tCartPole-v1\t\ttree\tlinear\t2\t8\t1.5", "column max_env_steps", "not a whole number"),
    ("seeds", "a\tCartPole-v1\t\ttree\tlinear\t\t8\t1000", "column seeds", "empty"),
]


@pytest.mark.parametrize("case, row, column, allowed", BROKEN, ids=[c[0] for c in BROKEN])
def test_broken_rows_name_file_line_experiment_column_and_allowed(tmp_path, case, row, column, allowed):
    path = _table(tmp_path, "ok\tCartPole-v1\t\ttree\tlinear\t1\t8\t1000", row)
    with pytest.raises(ConfigError) as err:
        load_experiments(path)
    message = str(err.value)
    assert f"{path}, line 4 (experiment 'a'), {column}: " in message
    assert allowed in message
    assert "line 3" not in message  # the good row is not blamed


def test_header_problems_and_duplicates_are_reported(tmp_path):
    path = _table(tmp_path, "a\tCartPole-v1\ttree\t1\t3", header="experiment\tenv\tmodel\tseeds\tcolour")
    with pytest.raises(ConfigError, match=r"line 2 \(header\): unknown column\(s\) colour; allowed: experiment, seeds"):
        load_experiments(path)
    path = _table(tmp_path, "a\tCartPole-v1\t1", header="experiment\tenv\tseeds")
    with pytest.raises(ConfigError, match=r"missing required column\(s\) model"):
        load_experiments(path)
    path = _table(tmp_path, "a\tCartPole-v1\t\ttree\tlinear\t1\t8\t1000", "a\tCartPole-v1\t\tmlp\t\t1\t8\t1000")
    with pytest.raises(
        ConfigError, match=r"line 4 \(experiment 'a'\), column experiment: duplicate name \(first on line 3\)"
    ):
        load_experiments(path)


def test_every_shipped_table_is_valid():
    for path in sorted((ROOT / "config").glob("*.tsv")):
        experiments = load_experiments(path)
        assert experiments, path


def _config_docs(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "tools"))
    import config_docs

    return config_docs


def test_generated_schema_and_readme_are_current(monkeypatch):
    for path, text in _config_docs(monkeypatch).generated_files().items():
        assert path.read_text() == text, f"{path} is stale: run python tools/config_docs.py"


def test_a_stale_generated_file_is_reported(tmp_path, monkeypatch):
    config_docs = _config_docs(monkeypatch)
    stale = tmp_path / "experiments.schema.yaml"
    stale.write_text("properties: {}\n")
    monkeypatch.setattr(config_docs, "SCHEMA_PATH", stale)
    assert config_docs.main(["--check"]) == 1 and stale.read_text() == "properties: {}\n"


def _record(folder: Path, config: TrainConfig | dict) -> None:
    folder.mkdir(parents=True)
    data = config.to_dict() if isinstance(config, TrainConfig) else config
    _signed(folder, {"config": data, "test_mean": 1.0})


def _signed(folder: Path, record: dict) -> None:
    (folder / "run.json").write_text(json.dumps({**record, "digest": record_digest(record)}))


def test_stale_runs_names_each_run_whose_recorded_config_is_not_its_rows(tmp_path):
    path = _table(tmp_path, "a\tCartPole-v1\t\ttree\tlinear\t3\t8\t1e5")
    (row,) = load_experiments(path)
    runs_dir = tmp_path / "runs"
    _record(runs_dir / "a/seed100", row.run_config(100))  # as the row says
    _record(runs_dir / "a/seed101", dataclasses.replace(row.run_config(101), popsize=6, episodes=3))
    (runs_dir / "a/seed102").mkdir()
    (runs_dir / "a/seed102/run.json").write_text("[1, 2]")  # no config in it; seed 103 is not a run of the row
    _record(runs_dir / "a/seed103", TrainConfig())
    where = f"{path}, line 3 (experiment 'a')"
    assert stale_runs([row], runs_dir) == [
        f"{runs_dir}/a/seed101/run.json: trained with episodes 3 (row: {TrainConfig().episodes}), popsize 6 (row: 8); "
        + where,
        f"{runs_dir}/a/seed102/run.json: not a run record (a JSON object); rerun training for this folder; {where}",
    ]
    edited = json.loads((runs_dir / "a/seed100/run.json").read_text())
    (runs_dir / "a/seed100/run.json").write_text(json.dumps({**edited, "test_mean": 9999}))
    assert stale_runs([row], runs_dir)[0] == (
        f"{runs_dir}/a/seed100/run.json: its fields do not match its digest (edited after the run?); rerun "
        f"training for this folder; {where}"
    )
    fields = row.run_config(100).to_dict()
    del fields["wrappers"]  # a run.json from before a setting existed: it ran the setting's default
    _signed(runs_dir / "a/seed100", {"config": fields})
    assert not stale_runs([row], runs_dir)[0].startswith(f"{runs_dir}/a/seed100/")
    del fields["popsize"]  # the row's popsize 8 is not the default a missing key stands for
    _signed(runs_dir / "a/seed100", {"config": fields})
    assert (
        stale_runs([row], runs_dir)[0] == f"{runs_dir}/a/seed100/run.json: trained with popsize None (row: 8); {where}"
    )


def test_the_shipped_runs_were_trained_with_their_rows_settings():
    """Every run folder the default and walker configs ship and report (config `shipped` and the
    walker study's own table) holds the config its row gives now."""
    import yaml

    tables = {"config/walker.tsv"}
    for name in ("config.yaml", "walker.yaml"):
        tables |= set(yaml.safe_load((ROOT / "config" / name).read_text())["shipped"])
    rows = [e for t in sorted(tables) for e in load_experiments(ROOT / t)]
    assert {e.name for e in rows} >= {"walker_tree_linear", "walker_growth_cold", "lander_growth_warm"}
    assert stale_runs(rows, ROOT / "results/runs") == []
