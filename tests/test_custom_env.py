"""Envs outside Gymnasium (issue 14.6): ``module:Env-v0`` ids and observation wrappers, with
the example env of docs/examples/corridor.py, from the CLI and from a table."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tree_es.cli import main
from tree_es.config import ConfigError, TrainConfig
from tree_es.experiments import load_experiments

ROOT = Path(__file__).resolve().parents[1]
DICT = '{"dict_obs": true}'


@pytest.fixture(autouse=True)
def examples_on_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(ROOT / "docs" / "examples"))


def test_a_dict_observation_env_trains_through_flatten_observation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    args = [
        "train",
        "--env",
        "corridor:Corridor-v0",
        "--env-kwargs",
        DICT,
        "--wrappers",
        "FlattenObservation",
        "--leaf",
        "constant",
        "--popsize",
        "6",
        "--max-env-steps",
        "3000",
        "--test-episodes",
        "10",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(args) == 0
    tree = json.loads((out / "tree.json").read_text())
    assert tree["env"] == "corridor:Corridor-v0" and tree["wrappers"] == ["FlattenObservation"]
    assert tree["feature_names"] == ["x0", "x1"]  # the flattened Dict: distance, position
    record = json.loads((out / "run.json").read_text())
    assert record["config"]["wrappers"] == ["FlattenObservation"] and record["solved"] is True
    capsys.readouterr()
    assert main(["evaluate", str(out / "tree.json"), "--episodes", "5"]) == 2  # the file's module: not allowed
    assert "pass --allow-import corridor" in capsys.readouterr().err
    assert main(["evaluate", str(out / "tree.json"), "--episodes", "5", "--allow-import", "corridor"]) == 0
    assert "corridor:Corridor-v0: mean" in capsys.readouterr().out


def test_without_the_wrapper_the_error_says_which_one(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["train", "--env", "corridor:Corridor-v0", "--env-kwargs", DICT, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "observation space Dict(" in err and "set wrappers to FlattenObservation" in err
    assert not (tmp_path / "r").exists()


def test_module_ids_and_wrappers_in_a_table(tmp_path: Path) -> None:
    path = tmp_path / "t.tsv"
    path.write_text(
        "experiment\tenv\tenv_kwargs\twrappers\tmodel\tseeds\n"
        f"ok\tcorridor:Corridor-v0\t{DICT}\tFlattenObservation\ttree\t1\n"
        f"bare\tcorridor:Corridor-v0\t{DICT}\t\ttree\t1\n"
        "nomodule\tnosuchmodule:Corridor-v0\t\t\ttree\t1\n"
        "badname\tcorridor:Corridor-v0\t\tFlatten\ttree\t1\n"
    )
    with pytest.raises(ConfigError) as err:
        load_experiments(path, allow_import=["corridor", "nosuchmodule"])
    lines = str(err.value).splitlines()
    assert len(lines) == 3
    assert lines[0].startswith(
        f"{path}, line 3 (experiment 'bare'), column env: corridor:Corridor-v0: observation space Dict("
    )
    assert lines[1] == (
        f"{path}, line 4 (experiment 'nomodule'), column env: cannot import module 'nosuchmodule' of "
        "'nosuchmodule:Corridor-v0' (ModuleNotFoundError: No module named 'nosuchmodule'); is it "
        "installed or on PYTHONPATH?"
    )
    assert lines[2].startswith(
        f"{path}, line 5 (experiment 'badname'), column wrappers: 'Flatten' is not allowed; "
        "expected names from FlattenObservation"
    )
    path.write_text("\n".join(path.read_text().splitlines()[:2]) + "\n")
    with pytest.raises(ConfigError, match=r"allow_import: \[corridor\]"):
        load_experiments(path)  # the module is not allowed
    (row,) = load_experiments(path, allow_import=["corridor"])
    assert row.config.wrappers == ("FlattenObservation",) and row.config.env_kwargs == {"dict_obs": True}


def test_wrappers_need_the_gymnasium_backend() -> None:
    with pytest.raises(ConfigError, match="wrappers: only the gymnasium backend applies wrappers, not envpool"):
        TrainConfig(env="CartPole-v1", wrappers=("FlattenObservation",), backend="envpool")
