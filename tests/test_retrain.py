"""tree-es retrain: a finished run retrained from its own run.json gives the same files."""

from __future__ import annotations

import shutil
from pathlib import Path

from tree_es.cli import main
from tree_es.retrain import differences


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
