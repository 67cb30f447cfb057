"""tools/primary_arms.py's seed counts for the walkers' count fallback (docs/decisions.md,
"The count fallback"): the smallest n in 10..30 whose exact Fisher power reaches the target."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def arms(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "tools"))
    import primary_arms

    return primary_arms


def test_count_seeds_takes_the_smallest_n_with_the_power(arms):
    # every tree run walks, no baseline run: 10 vs 10 can only come out 10-0, p = 1 / C(20, 10)
    n, powers = arms.count_seeds(1.0, 0.0, "greater", 0.0125, 0.8)
    assert n == 10 and powers == [(10, 1.0)]
    # no difference to detect: the power stays near the level, so the rule's cap, 30
    n, powers = arms.count_seeds(0.5, 0.5, "greater", 0.0125, 0.8)
    assert n == 30 and [k for k, _ in powers] == list(range(10, 31, 2)) and max(p for _, p in powers) < 0.0125
    # in between, the power rises with n and the first n past 0.8 is taken
    n, powers = arms.count_seeds(0.9, 0.3, "greater", 0.0125, 0.8)
    assert powers[-1] == (n, powers[-1][1]) and powers[-1][1] >= 0.8 and all(p < 0.8 for _, p in powers[:-1])
