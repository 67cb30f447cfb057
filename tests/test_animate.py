"""The rollout-beside-the-tree animation (tree_es.study.animate): frames, lit paths, start seeds."""

from __future__ import annotations

import math

import imageio.v3 as iio
import numpy as np
import pytest
from test_interpret import SEEDS, cart_tree, meta_of

from tree_es.fitness import episode_seeds
from tree_es.models import MLPModel, TreeModel
from tree_es.records import write_json
from tree_es.study import animate as an
from tree_es.study import interpret as it


@pytest.fixture
def tree_json(tmp_path):
    model = TreeModel(cart_tree())
    write_json(tmp_path / "tree.json", meta_of(model))
    return tmp_path / "tree.json"


def test_positions_and_paths_of_the_hand_tree():
    tree = cart_tree()  # pre-order: 0 split, 1 leaf, 2 split, 3 leaf, 4 leaf
    assert an.tree_positions(tree) == {0: (0.75, 0.0), 1: (0.0, -1.0), 2: (1.5, -1.0), 3: (1.0, -2.0), 4: (2.0, -2.0)}
    assert an.leaf_paths(tree) == {1: (0, 1), 3: (0, 2, 3), 4: (0, 2, 4)}


def test_frames_follow_the_leaf_of_every_shown_step(tree_json, tmp_path):
    out = tmp_path / "a" / "cart.gif"
    anim = an.animate_tree_rollout(tree_json, out, max_frames=6, max_steps=30, dpi=40)
    assert anim.path == out and out.is_file() and anim.n_bytes == out.stat().st_size
    assert anim.seed == SEEDS[0]  # no eval.csv, no run.json: run seed 0's first test seed
    assert anim.length == 30 and anim.steps == [0, 6, 12, 17, 23, 29]
    assert iio.imread(out).shape[0] == len(anim.steps) == len(anim.leaves) == len(anim.paths)
    # the leaves shown are the ones the policy used at those steps
    trace = it.trace_episodes(TreeModel(cart_tree()), meta_of(TreeModel(cart_tree())), [anim.seed], max_steps=30)
    assert anim.leaves == trace["leaf"].iloc[anim.steps].tolist()
    paths = an.leaf_paths(cart_tree())
    assert anim.paths == [paths[leaf] for leaf in anim.leaves]
    changes = [i for i in range(1, len(anim.leaves)) if anim.leaves[i] != anim.leaves[i - 1]]
    assert changes, "the fixed seed should show a leaf change"
    assert all(anim.paths[i] != anim.paths[i - 1] for i in changes)
    assert all(p[0] == 0 and p[-1] == leaf for p, leaf in zip(anim.paths, anim.leaves))


def test_gif_is_thinned_to_fit_and_the_lists_stay_in_step(tree_json, tmp_path):
    anim = an.animate_tree_rollout(tree_json, tmp_path / "small.gif", max_frames=8, max_steps=20, dpi=30, max_bytes=1)
    assert len(anim.steps) == 2 and iio.imread(anim.path).shape[0] == 2
    assert anim.steps == [0, 11] and len(anim.leaves) == len(anim.paths) == 2


def test_mlp_has_no_tree_to_animate(tmp_path):
    mlp = MLPModel((4, 2, 2), np.zeros(16))
    write_json(tmp_path / "tree.json", meta_of(mlp))
    with pytest.raises(ValueError, match="no tree"):
        an.animate_tree_rollout(tmp_path / "tree.json", tmp_path / "x.gif")


def test_pendulum_start_seed_hangs_down():
    seeds = [int(s) for s in episode_seeds(0, "test", 0, 200)]
    seed = an.hanging_seed("Pendulum-v1", {}, seeds)
    from tree_es.policy import make_env

    env = make_env("Pendulum-v1")
    angles = [an.initial_angle(env.reset(seed=s)[0]) for s in seeds[: seeds.index(seed) + 1]]
    env.close()
    assert abs(angles[-1]) >= math.pi - an.HANGING_TOL
    assert all(abs(a) < math.pi - an.HANGING_TOL for a in angles[:-1])  # the first such seed
    with pytest.raises(ValueError, match="hanging down"):
        an.hanging_seed("Pendulum-v1", {}, seeds[: seeds.index(seed)])
    with pytest.raises(ValueError, match="start"):
        an._starts_down("Pendulum-v1", "upside")


def test_pruned_drawing_keeps_only_reached_nodes_with_their_saved_numbers(tree_json, tmp_path):
    trace = it.trace_episodes(TreeModel(cart_tree()), meta_of(TreeModel(cart_tree())), [SEEDS[0]], max_steps=3)
    reached = set(trace["leaf"])
    anim = an.animate_tree_rollout(tree_json, tmp_path / "p.gif", max_frames=3, max_steps=3, dpi=30)
    assert set(anim.leaves) == reached and reached <= set(anim.drawn)
    assert not ({1, 3, 4} - reached) & set(anim.drawn)
    full = an.animate_tree_rollout(tree_json, tmp_path / "f.gif", max_frames=3, max_steps=3, dpi=30, prune=False)
    assert full.drawn == (0, 1, 2, 3, 4) and full.leaves == anim.leaves
