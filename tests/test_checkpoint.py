"""Checkpoints (tree_es.checkpoint): every State field survives, other configs and code are
refused by the header alone, and a planted payload never runs (library, CLI, Snakemake)."""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tree_es import checkpoint, search
from tree_es.checkpoint import MAGIC, CheckpointMismatch, read_header, save_checkpoint
from tree_es.config import TrainConfig
from tree_es.fitness import Evaluator

SMALL = dict(
    env="CartPole-v1",
    leaf="linear",
    init_depth=1,
    popsize=4,
    episodes=1,
    max_generations=3,
    max_env_steps=0,
    validate_every=1,
    val_episodes=2,
    test_episodes=2,
    patience=2,
)


class Payload:
    """Unpickling this writes a marker file: proof that a checkpoint's payload ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (os.system, (f"touch {self.marker}",))


def _state(cfg: TrainConfig) -> search.State:
    with Evaluator(cfg.env, {}, 0) as ev:
        state = search._initial_state(cfg, ev)
    state.log.append({"generation": 1, "best": 3.5})
    state.current_best = (np.arange(3.0), 1.5)
    return state


def test_every_state_field_round_trips(tmp_path: Path) -> None:
    cfg = TrainConfig(**SMALL)
    state = _state(cfg)
    path = tmp_path / "x.ckpt"
    save_checkpoint(path, cfg, state)
    back = search.load_checkpoint(path, cfg)
    for f in dataclasses.fields(search.State):  # generic: a field added later is saved too
        a, b = getattr(state, f.name), getattr(back, f.name)
        if f.name == "opt":
            np.testing.assert_array_equal(a.mean, b.mean)
            assert a.sigma == b.sigma and a.popsize == b.popsize
            np.testing.assert_array_equal(a.ask(), b.ask())  # same random stream
        elif f.name == "model":
            assert a.to_dict() == b.to_dict()
        elif f.name in ("growth_rng", "restart_rng"):
            assert a.bit_generator.state == b.bit_generator.state
        elif f.name == "current_best":
            np.testing.assert_array_equal(a[0], b[0])
            assert a[1] == b[1]
        else:
            assert a == b, f.name
    header, _ = read_header(path)
    assert header["generation"] == 0 and header["config"] == cfg.fingerprint() and not list(tmp_path.glob("*.tmp"))


def test_another_config_another_package_and_damage_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = TrainConfig(**SMALL)
    path = tmp_path / "x.ckpt"
    save_checkpoint(path, cfg, _state(cfg))
    with pytest.raises(CheckpointMismatch, match=r"belongs to another config \(differs in: popsize\); move .* --fresh"):
        search.load_checkpoint(path, TrainConfig(**{**SMALL, "popsize": 8}))
    monkeypatch.setattr(checkpoint, "_package", lambda: "0123456789abcdef")
    with pytest.raises(CheckpointMismatch, match="written by other tree-es code"):
        search.load_checkpoint(path, cfg)
    monkeypatch.undo()
    path.write_bytes(path.read_bytes()[:-5])
    with pytest.raises(CheckpointMismatch, match="damaged"):
        search.load_checkpoint(path, cfg)
    path.write_bytes(b"garbage")
    with pytest.raises(CheckpointMismatch, match="not a tree-es checkpoint"):
        search.load_checkpoint(path, cfg)


def _plant(path: Path, marker: Path, cfg: TrainConfig, kind: str) -> None:
    """A hostile checkpoint: an old-style bare pickle, or our format with a forged header."""
    payload = pickle.dumps(Payload(marker))
    path.parent.mkdir(parents=True, exist_ok=True)
    if kind == "pickle":
        path.write_bytes(payload)
        return
    header = {
        "format": checkpoint.FORMAT,
        "version": checkpoint.VERSION,
        "package": checkpoint._package(),
        "config": cfg.fingerprint(),
        "generation": 3,
        "length": len(payload),
        "hmac": "0" * 64,
    }
    path.write_bytes(MAGIC + json.dumps(header).encode() + b"\n" + payload)


@pytest.mark.parametrize("kind", ["pickle", "forged"])
def test_a_planted_payload_does_not_run(tmp_path: Path, kind: str) -> None:
    cfg = TrainConfig(**SMALL)
    marker = tmp_path / "ran"
    path = tmp_path / "x.ckpt"
    _plant(path, marker, cfg, kind)
    with pytest.raises(CheckpointMismatch, match="not a tree-es checkpoint|not signed with this user's key"):
        search.load_checkpoint(path, cfg)
    assert not marker.exists()


def test_a_planted_payload_does_not_run_from_the_cli(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    cfg = TrainConfig(**SMALL)
    _plant(tmp_path / "run.checkpoint.pkl", marker, cfg, "forged")
    args = ["train", "--out", str(tmp_path / "run"), "--quiet"]
    for key, value in SMALL.items():
        args += ["--" + key.replace("_", "-"), str(value)]
    p = subprocess.run([sys.executable, "-m", "tree_es.cli", *args], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "not signed with this user's key" in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    assert not marker.exists() and sorted(p.name for p in tmp_path.iterdir()) == [
        "run.checkpoint.pkl"
    ]  # nothing written


def test_the_pipeline_moves_a_refused_checkpoint_aside_and_starts_fresh(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = TrainConfig(**SMALL)
    ckpt = tmp_path / "ckpt" / "seed0.ckpt"
    save_checkpoint(ckpt, TrainConfig(**{**SMALL, "popsize": 6}), _state(TrainConfig(**{**SMALL, "popsize": 6})))
    record = search.train(cfg, tmp_path / "run", checkpoint_path=ckpt, on_mismatch="move")
    assert record["resumed_from_generation"] is None and record["generations"] == 3
    moved = list(ckpt.parent.glob("seed0.ckpt.refused-*"))
    assert len(moved) == 1 and read_header(moved[0])[0]["config"] != cfg.fingerprint()  # kept, not deleted
    line = capsys.readouterr().err.strip().splitlines()[0]
    assert "belongs to another config (differs in: popsize)" in line and f"moved it to {moved[0]}" in line


@pytest.mark.slow
def test_a_planted_payload_does_not_run_from_snakemake(tmp_path: Path) -> None:
    from test_workflow import copy_workflow, snakemake

    work = copy_workflow(tmp_path / "wf")
    table = work / "config" / "one.tsv"
    table.write_text(
        "experiment\tenv\tmodel\tseeds\tpopsize\tepisodes\tmax_generations\tmax_env_steps\t"
        "validate_every\tval_episodes\ttest_episodes\n"
        "one\tCartPole-v1\ttree\t1\t4\t1\t2\t0\t1\t2\t2\n"
    )
    marker = tmp_path / "ran"
    from tree_es.experiments import load_experiments

    row = load_experiments(table)[0]
    seed = row.runs()[0][1]
    _plant(work / f"results/checkpoints/one/seed{seed}.ckpt", marker, row.run_config(seed), "forged")
    p = snakemake(
        work, "--cores", "1", "--config", "experiments=config/one.tsv", "--", f"results/runs/one/seed{seed}/run.json"
    )
    assert p.returncode == 0, p.stderr[-3000:]
    assert not marker.exists()
    log = (work / f"logs/train/one/seed{seed}.log").read_text()
    assert "not signed with this user's key" in log and "moved it to" in log and "starting fresh" in log
    assert list((work / "results/checkpoints/one").glob(f"seed{seed}.ckpt.refused-*"))
