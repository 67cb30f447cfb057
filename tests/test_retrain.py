"""tree-es retrain: a finished run retrained from its own run.json gives the same files."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tree_es.cli import main
from tree_es.retrain import differences, retrain
from tree_es.study.primary import load_family

ROOT = Path(__file__).resolve().parents[1]


def test_a_run_retrains_to_the_same_files_and_a_changed_file_is_named(tmp_path: Path, capsys) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    args = ["--env", "CartPole-v1", "--max-env-steps", "6000", "--val-episodes", "2", "--test-episodes", "2"]
    assert main(["train", "--quiet", "--out", str(a), *args]) == 0
    capsys.readouterr()
    assert main(["retrain", str(a), "--out", str(b), "--quiet"]) == 0
    assert "the same tree.json, eval.csv and log.csv" in capsys.readouterr().out
    assert differences(a, b) == []
    c = tmp_path / "c"
    shutil.copytree(b, c)
    (c / "eval.csv").write_text((c / "eval.csv").read_text().replace(",2", ",3", 1))
    lines = (c / "log.csv").read_text().splitlines()
    cells = lines[2].split(",")
    cells[3] = "999.0"  # wall_s: not a result
    lines[2] = ",".join(cells)
    (c / "log.csv").write_text("\n".join(lines) + "\n")
    assert differences(a, c) == ["eval.csv"]
    cells[4] = "1e9"  # best: a result, in generation 2
    lines[2] = ",".join(cells)
    (c / "log.csv").write_text("\n".join(lines) + "\n")
    assert differences(a, c) == ["eval.csv", "log.csv (from generation 2)"]


PRIMARY_ARMS = [
    (comparison.name, arm)
    for comparison in load_family(ROOT / "config" / "primary.yaml").registered
    for arm in (str(comparison.tree), str(comparison.baseline))
]


@pytest.mark.slow
@pytest.mark.parametrize(("comparison", "arm"), PRIMARY_ARMS, ids=[f"{c}-{a}" for c, a in PRIMARY_ARMS])
def test_a_shipped_run_of_each_primary_arm_retrains_to_the_same_files(
    comparison: str, arm: str, tmp_path: Path
) -> None:
    # the shipped run was trained on another machine than (most of) those this runs on: the
    # pinned BLAS kernels (tree_es._kernels) make the files the same on every AVX2 x86-64 CPU
    shipped = sorted((ROOT / "results" / "runs" / arm).glob("seed*/run.json"))
    if not shipped:
        pytest.skip(f"{comparison}: no run of {arm} has shipped yet")
    record, differ = retrain(shipped[0].parent, tmp_path / "again")
    assert differ == [], f"{shipped[0].parent} retrained on {record['machine'].get('cpu')}: {differ} differ"
