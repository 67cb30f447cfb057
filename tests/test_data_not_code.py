"""Data files never execute: a ``module:Env-v0`` id in a model file or a table imports its module
only when the user allows it (--allow-import, allow_import in the workflow config); a module
that exits while it is imported is an error; the pipeline's config files and tables are read as
bounded data (docs/bad_input.md, "Data files never execute")."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_workflow import copy_workflow, snakemake

from tree_es.cli import main
from tree_es.policy import ALLOW_ENV

ROOT = Path(__file__).resolve().parents[1]
TREE = json.loads((ROOT / "tests" / "data" / "lander_tree.json").read_text())
#: a module with a side effect on import: it writes a marker file (its name in MARKER_ENV)
MARKER_MODULE = "import os, pathlib\npathlib.Path(os.environ['MARKER']).write_text('imported')\n"


@pytest.fixture
def marker(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """`side_effect_env` on sys.path and PYTHONPATH; importing it writes the returned file."""
    (tmp_path / "side_effect_env.py").write_text(MARKER_MODULE)
    (tmp_path / "exit_env.py").write_text("import sys\nsys.exit(0)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv("MARKER", str(tmp_path / "marker"))
    monkeypatch.delenv(ALLOW_ENV, raising=False)
    sys.modules.pop("side_effect_env", None)
    return tmp_path / "marker"


def _model(tmp_path: Path, env: str) -> Path:
    path = tmp_path / "m.json"
    path.write_text(json.dumps({**TREE, "env": env}))
    return path


def test_evaluate_imports_nothing_a_model_file_names(
    tmp_path: Path, marker: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = _model(tmp_path, "side_effect_env:LunarLander-v3")
    assert main(["evaluate", str(model), "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "names module 'side_effect_env'" in err and "pass --allow-import side_effect_env" in err
    assert not marker.exists()
    assert main(["show", str(model)]) == 0 and not marker.exists()  # show never makes the env
    assert main(["evaluate", str(model), "--episodes", "1", "--allow-import", "side_effect_env"]) == 0
    assert marker.exists() and ALLOW_ENV not in os.environ  # the allowance ends with the command


def test_train_imports_nothing_a_config_file_names(
    tmp_path: Path, marker: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "c.json").write_text(json.dumps({"env": "side_effect_env:CartPole-v1"}))
    assert main(["train", "--config", str(tmp_path / "c.json"), "--out", str(tmp_path / "r"), "--quiet"]) == 2
    assert "pass --allow-import side_effect_env" in capsys.readouterr().err
    assert not marker.exists() and not (tmp_path / "r").exists()


def test_a_module_that_exits_on_import_is_an_error_not_a_silent_exit_0(
    tmp_path: Path, marker: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = _model(tmp_path, "exit_env:LunarLander-v3")
    assert main(["evaluate", str(model), "--episodes", "1", "--allow-import", "exit_env"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot import module 'exit_env'" in err and "SystemExit: 0" in err


def test_a_table_row_naming_a_module_is_refused_before_any_job_even_in_a_dry_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    work = copy_workflow(tmp_path / "wf")
    (work / "side_effect_env.py").write_text(MARKER_MODULE)  # in the working directory, importable
    (work / "config/evil.tsv").write_text(
        "experiment\tenv\tmodel\tseeds\nok\tCartPole-v1\ttree\t1\nevil\tside_effect_env:CartPole-v1\ttree\t1\n"
    )
    monkeypatch.delenv(ALLOW_ENV, raising=False)
    start = time.monotonic()
    result = subprocess.run(
        [sys.executable, "-m", "snakemake", "-n", "--config", "experiments=config/evil.tsv"],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "MARKER": str(work / "marker"), "PYTHONPATH": str(work)},
    )
    out = result.stdout + result.stderr
    assert result.returncode != 0 and "Job stats" not in out and "rule train" not in out
    assert (
        "config/evil.tsv, line 3 (experiment 'evil'), column env: 'side_effect_env:CartPole-v1' names module "
        "'side_effect_env'" in out
    )
    assert "allow_import: [side_effect_env]" in out
    assert not (work / "marker").exists()
    assert time.monotonic() - start < 60


@pytest.mark.slow  # two Snakemake starts
def test_the_pipeline_refuses_an_alias_bomb_config_and_a_name_too_long_for_a_file(tmp_path: Path) -> None:
    work = copy_workflow(tmp_path / "wf")
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    (work / "config/bomb.yaml").write_text("\n".join([*lines, "shipped: *a8"]) + "\n")
    start = time.monotonic()
    out = snakemake(work, "-n", "--configfile", "config/test.yaml", "config/bomb.yaml", timeout=60)
    text = out.stdout + out.stderr
    assert out.returncode != 0 and "config/bomb.yaml: not a YAML config file: an alias (*a0)" in text
    assert time.monotonic() - start < 30
    (work / "config/long.tsv").write_text(f"experiment\tenv\tmodel\tseeds\n{'n' * 300}\tCartPole-v1\ttree\t1\n")
    out = snakemake(work, "-n", "--config", "experiments=config/long.tsv", timeout=60)
    text = out.stdout + out.stderr
    assert out.returncode != 0 and "Job stats" not in text
    assert "column experiment:" in text and "of at most 200 characters" in text
