"""The random policy that anchors the across-environment aggregate (tree_es.study.anchors)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from tree_es.study import anchors


def test_the_random_policy_is_seeded_and_written(tmp_path):
    a = anchors.random_returns("CartPole-v1", episodes=5, seed=3)
    np.testing.assert_array_equal(a, anchors.random_returns("CartPole-v1", episodes=5, seed=3))
    assert not np.array_equal(a, anchors.random_returns("CartPole-v1", episodes=5, seed=4))
    # a random CartPole policy falls within a few dozen steps: far from the 475 threshold
    assert 8 <= a.min() and a.max() < 100
    out = tmp_path / "random_policy.csv"
    table = anchors.write_random_policy([("CartPole-v1", "CartPole-v1", None)], out, episodes=5, seed=3)
    assert list(table.columns) == anchors.COLUMNS
    assert pd.read_csv(out)["random_mean"].iloc[0] == a.mean()
    assert anchors.read_anchors(out) == {"CartPole-v1": a.mean()}
    assert anchors.read_anchors(tmp_path / "absent.csv") == {}
