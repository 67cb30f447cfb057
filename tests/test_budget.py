"""tree_es.study.budget: validation steps placed on the generations (exact values on hand-made
logs and on a real run of fixed-length episodes), and whether curves had flattened."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from test_aggregate import write_fake_run

from tree_es.study import budget, flatness
from tree_es.study.aggregate import aggregate, read_run


def _log() -> pd.DataFrame:
    """Four generations: 1 and 3 validated, 3 grew (log.csv writes booleans as true/false)."""
    return pd.DataFrame(
        {
            "generation": [1, 2, 3, 4],
            "env_steps": [100, 200, 300, 400],
            "val_score": [1.0, math.nan, 2.0, math.nan],
            "grew": ["false", "false", "true", "false"],
        }
    )


def test_validation_steps_spread_the_total_by_candidates_validated():
    log = _log()
    # 2 + 2 candidates: 300 steps each
    np.testing.assert_array_equal(budget.validation_steps(log, 1200), [600, 600, 1200, 1200])
    # growth by visit counts plays one candidate more in generation 3: 5 candidates, 240 each
    np.testing.assert_array_equal(budget.validation_steps(log, 1200, visits=True), [480, 480, 1200, 1200])
    # and a dropped last generation validates the mean after the last row: 6 candidates, 200 each
    np.testing.assert_array_equal(budget.validation_steps(log, 1200, True, True), [400, 400, 1000, 1000])
    assert np.isnan(budget.validation_steps(log, math.nan)).all()
    unvalidated = log.assign(val_score=math.nan)
    np.testing.assert_array_equal(budget.validation_steps(unvalidated, 0), [0, 0, 0, 0])


def test_validation_steps_to_solve_count_up_to_the_solving_validation():
    log = _log()
    # solved by generation 3's validation: 2 candidates before it and its own 2, not its growth
    assert budget.validation_steps_to_solve(log, 1200, 300, 3, visits=True, dropped=True) == 800
    # without generation_solved, the first generation whose training steps reached the solve
    assert budget.validation_steps_to_solve(log, 1200, 300, None) == 1200
    # solved at training steps beyond its generation's row: the validation after a dropped generation
    assert budget.validation_steps_to_solve(log, 1200, 450, 4, dropped=True) == 1200
    assert math.isnan(budget.validation_steps_to_solve(log, 1200, math.nan, None))
    assert math.isnan(budget.validation_steps_to_solve(log, math.nan, 300, 3))


def test_aggregate_places_validation_steps_in_curves_and_summary(tmp_path):
    write_fake_run(
        tmp_path / "a",
        steps=(100, 200, 300),
        validated=(True, False, True),
        val_steps=40,
        test=(500.0, 490.0),
        steps_to_solve=300,
        generation_solved=3,
    )
    write_fake_run(tmp_path / "b", seed=1, steps=(100, 200), validated=(True, True), val_steps=30)
    expected = [{"experiment": "e", "seed": s, "path": str(tmp_path / f)} for s, f in ((0, "a"), (1, "b"))]
    summary, curves, _ = aggregate(expected)
    a = curves[curves["seed"] == 0]
    assert a[budget.VAL_STEPS].tolist() == [40, 40, 80]
    assert a[budget.STEPS].tolist() == [140, 240, 380]
    assert curves[curves["seed"] == 1][budget.STEPS].tolist() == [130, 260]
    assert summary["val_env_steps"].tolist() == [80, 60]
    assert summary[budget.STEPS].tolist() == [380, 260]
    assert summary[budget.STEPS_TO_SOLVE].iloc[0] == 380 and math.isnan(summary[budget.STEPS_TO_SOLVE].iloc[1])
    assert summary["steps_to_solve"].iloc[0] == 300  # the training part stays as run.json has it


def test_a_real_run_of_fixed_length_episodes_gets_its_exact_validation_steps(tmp_path):
    from tree_es.config import TrainConfig
    from tree_es.search import train

    # Pendulum's episodes are all 200 steps: every validation of n candidates costs
    # n x val_episodes x 200, so the spread must be exact, growths by visits and the
    # validation after the dropped last generation included
    config = TrainConfig(
        env="Pendulum-v1",
        growth="visits",
        patience=1,
        max_env_steps=9000,
        episodes=1,
        popsize=6,
        val_episodes=2,
        validate_every=2,
        test_episodes=1,
        seed=3,
    )
    train(config, tmp_path / "run")
    record = json.loads((tmp_path / "run" / "run.json").read_text())
    row, log = read_run(tmp_path / "run", "e")
    assert log["env_steps"].iloc[-1] < record["env_steps"]  # the last generation was dropped
    assert log["grew"].astype(str).str.lower().eq("true").any()
    per_generation = np.diff(np.concatenate([[0.0], log[budget.VAL_STEPS].to_numpy()]))
    units = budget.validation_units(log, visits=True)
    np.testing.assert_array_equal(per_generation, units * 2 * 200)
    assert record["val_env_steps"] == (units.sum() + 1) * 2 * 200
    assert row[budget.STEPS] == record["env_steps"] + record["val_env_steps"]


def test_carry_forward_leaves_out_points_without_steps():
    grid = np.array([0.0, 10.0, 25.0])
    np.testing.assert_array_equal(budget.carry_forward([10, np.nan, 20], [1.0, 9.0, 2.0], grid), [np.nan, 1, 2])
    assert np.isnan(budget.carry_forward([np.nan], [1.0], grid)).all()


def _curves() -> pd.DataFrame:
    rows = []
    runs = {
        ("tree/linear", 0): ([10, 50, 70, 90, 100], [0.0, 10.0, 20.0, 30.0, 40.0]),
        ("tree/linear", 1): ([10, 60, 100], [0.0, 20.0, 30.0]),
        ("mlp", 0): ([10, 50], [5.0, 25.0]),  # stopped early: carried forward flat
        ("linear", 0): ([10, 70, 95], [0.0, 10.0, 10.25]),
    }
    for (label, seed), (x, y) in runs.items():
        rows += [
            {"experiment": label, "label": label, "seed": seed, budget.STEPS: a, "incumbent_val": b}
            for a, b in zip(x, y)
        ]
    return pd.DataFrame(rows)


def test_late_gains_compare_the_last_fifth_with_the_one_before():
    gains = flatness.late_gains(_curves(), "label").set_index("label")
    assert gains.index.tolist() == ["tree/linear", "mlp", "linear"]
    # at 60, 80 and 100 steps (the longest run's end): tree/linear's runs hold 10 and 20,
    # 20 and 20, 40 and 30; the IQM of two is their mean
    tl = gains.loc["tree/linear"]
    assert (tl["runs"], tl["start"], tl["before"], tl["late"], tl["end"]) == (2, 0.0, 15.0, 20.0, 35.0)
    assert (tl["gain"], tl["gain_before"], bool(tl["rising"])) == (15.0, 5.0, True)
    mlp = gains.loc["mlp"]
    assert (mlp["gain"], mlp["gain_before"], bool(mlp["rising"])) == (0.0, 0.0, False)
    # linear gained 0.25 over the last fifth, less than 5% of its rise of 10.25: flattened
    lin = gains.loc["linear"]
    assert (lin["gain"], lin["end"] - lin["start"], bool(lin["rising"])) == (0.25, 10.25, False)
    assert bool(flatness.late_gains(_curves(), "label", flat_share=0.02).set_index("label").loc["linear", "rising"])


def test_late_gains_of_no_curves_is_empty():
    assert flatness.late_gains(pd.DataFrame(), "label").empty
    assert flatness.late_gains(_curves().assign(**{budget.STEPS: math.nan}), "label").empty  # no validation totals


@pytest.mark.parametrize("value", ["incumbent_val", "best_so_far"])
def test_late_gains_read_the_column_asked_for(value):
    curves = _curves().assign(best_so_far=lambda f: 2 * f["incumbent_val"])
    gains = flatness.late_gains(curves, "label", value=value).set_index("label")
    assert gains.loc["tree/linear", "gain"] == (15.0 if value == "incumbent_val" else 30.0)
