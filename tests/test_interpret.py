"""Reading trees on their test episodes (tree_es.study.interpret): leaves, switches, phases, rules."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from tree_es.fitness import Evaluator, episode_seeds
from tree_es.functions import Constant, Linear
from tree_es.modelfile import model_record
from tree_es.models import MLPModel, TreeModel
from tree_es.policy import Adapter, make_env
from tree_es.records import record_digest, write_json
from tree_es.study import interpret as it
from tree_es.tree import Node, Tree

ENV = "CartPole-v1"


def cart_tree() -> Tree:
    """Pre-order 0: pole_angle + 0.5 pole_angular_velocity > 0 -> 1: push_right;
    else 2: cart_velocity > 0 -> 3: push_left, else 4: push_left."""
    root = Node(Linear(4, 1, np.array([0.0, 0.0, 1.0, 0.5, 0.0])))
    right = Node(Constant(4, 2, np.array([0.0, 1.0])), root)
    inner = Node(Linear(4, 1, np.array([0.0, 1.0, 0.0, 0.0, 0.0])), root)
    inner.left = Node(Constant(4, 2, np.array([1.0, 0.0])), inner)
    inner.right = Node(Constant(4, 2, np.array([1.0, 0.0])), inner)
    inner.n_nodes, inner.n_weights = 3, 9
    root.left, root.right = right, inner
    root.n_nodes, root.n_weights = 5, 16
    tree = Tree(root, 4, 2, "constant")
    tree.check()
    return tree


def meta_of(model, leaf: str = "constant") -> dict:
    env = make_env(ENV)
    adapter = Adapter.for_env(env, ENV, leaf)
    env.close()
    return model_record(model, ENV, {}, adapter)


SEEDS = [int(s) for s in episode_seeds(0, "test", 0, 3)]


@pytest.fixture(scope="module")
def trace() -> pd.DataFrame:
    model = TreeModel(cart_tree())
    return it.trace_episodes(model, meta_of(model), SEEDS)


def test_trace_matches_the_batched_evaluator(trace):
    model = TreeModel(cart_tree())
    with Evaluator(ENV, {}) as ev:
        ep = ev.episodes(model.layout(), model.get_weights()[None, :], np.asarray(SEEDS), count=True)
    counts = ep.counts[0]
    by_leaf = trace.groupby("leaf").size()
    assert {k: int(v) for k, v in by_leaf.items()} == {1: counts[1], 3: counts[3], 4: counts[4]}
    eps = it.episode_table(trace)
    assert eps["length"].tolist() == ep.lengths[0].tolist() == [500, 500, 500]
    assert eps["return"].tolist() == ep.returns[0].tolist()


def test_leaves_follow_the_split_on_the_recorded_observations(trace):
    goes_left = trace["obs_pole_angle"] + 0.5 * trace["obs_pole_angular_velocity"] > 0
    assert (trace.loc[goes_left, "leaf"] == 1).all()
    assert set(trace.loc[~goes_left, "leaf"]) == {3, 4}
    assert (trace["action"] == np.where(goes_left, 1, 0)).all()
    assert trace.attrs["feature_names"][2] == "pole_angle" and trace.attrs["discrete"]


def test_episode_table_exact_counts_on_fixed_seeds(trace):
    eps = it.episode_table(trace)
    assert list(eps.columns) == it.EPISODE_COLUMNS
    assert eps["seed"].tolist() == SEEDS
    assert eps["action_switches"].tolist() == [348, 364, 364]
    assert eps["leaf_switches"].tolist() == [423, 364, 431]
    assert eps["leaves_visited"].tolist() == [3, 2, 3]
    assert eps["regions_visited"].tolist() == [3, 2, 3]  # each leaf has one action here
    # the same switches counted directly
    for e, group in trace.groupby("episode"):
        a = group["action"].to_numpy()
        assert eps.loc[e, "action_switches"] == int((a[1:] != a[:-1]).sum())


def test_leaf_table(trace):
    leaves = it.leaf_table(trace).set_index("leaf")
    assert leaves["visits"].to_dict() == {1: 750, 3: 505, 4: 245}
    assert leaves.loc[1, "share"] == pytest.approx(0.5)
    assert leaves.loc[1, "action"] == "push_right" and leaves.loc[3, "p_push_left"] == 1.0
    assert leaves["episodes"].to_dict() == {1: 3, 3: 3, 4: 2}
    text = it.describe_leaves(it.leaf_table(trace), it.phase_table(trace), True)
    assert (
        text[0]
        == "Leaf 1 takes 50.0% of the test steps and acts throughout; it chooses push_right in 100% of its steps."
    )


def test_linear_and_mlp_policies_get_the_same_switch_metric():
    lin = Tree(Node(Linear(4, 2, np.array([0.0, 0, -1, -0.5, 0, 0, 0, 1, 0.5, 0]))), 4, 2, "linear")
    model = TreeModel(lin, "linear")
    trace = it.trace_episodes(model, meta_of(model, "linear"), SEEDS[:1])
    eps = it.episode_table(trace)
    a = trace["action"].to_numpy()
    assert set(trace["leaf"]) == {0} and eps["leaves_visited"].iloc[0] == 1
    assert eps["action_switches"].iloc[0] == int((a[1:] != a[:-1]).sum()) > 0
    mlp = MLPModel((4, 2, 2), np.linspace(-1, 1, 16))
    trace = it.trace_episodes(mlp, meta_of(mlp), SEEDS[:1], max_steps=20)
    with Evaluator(ENV, {}, nsteps=20) as ev:
        ep = ev.episodes(mlp.layout(), mlp.get_weights()[None, :], np.asarray(SEEDS[:1]))
    assert len(trace) == ep.lengths[0, 0] <= 20 and set(trace["leaf"]) == {-1}
    assert it.episode_table(trace)["regions_visited"].iloc[0] == trace["action"].nunique()


def test_rules_table_full_conditions_and_pruning():
    tree = cart_tree()
    env = make_env(ENV)
    ad = Adapter.for_env(env, ENV, "constant")
    rules = it.rules_table(tree, ad.feature_names, ad.action_names, True, [10, 6, 4, 3, 1])
    assert list(rules.columns) == it.RULE_COLUMNS
    assert rules["leaf"].tolist() == [1, 3, 4] and rules["depth"].tolist() == [1, 2, 2]
    assert rules["conditions"].iloc[0] == "1*pole_angle + 0.5*pole_angular_velocity + 0 > 0"
    assert rules["conditions"].iloc[2] == (
        "1*pole_angle + 0.5*pole_angular_velocity + 0 <= 0 and 1*cart_velocity + 0 <= 0"
    )
    assert rules["rule"].tolist() == ["action: push_right", "action: push_left", "action: push_left"]
    assert rules["share"].tolist() == pytest.approx([0.6, 0.3, 0.1])
    # leaf 4 and then split 2 never reached: their conditions leave the path
    pruned = it.rules_table(tree, ad.feature_names, ad.action_names, True, [10, 6, 4, 4, 0])
    assert pruned["leaf"].tolist() == [1, 3]
    assert pruned["conditions"].tolist()[1] == "1*pole_angle + 0.5*pole_angular_velocity + 0 <= 0"
    assert it.rules_table(tree, ad.feature_names, ad.action_names)["visits"].isna().all()


def _pendulum_trace() -> pd.DataFrame:
    # angles 0.1 (balance), 3.0 and -2.0 (swing-up); torque along the velocity in 2 of 3 swing-up steps
    angle = np.array([0.1, 0.1, 3.0, 3.0, -2.0, 3.0])
    frame = pd.DataFrame(
        {
            "episode": 0,
            "seed": 0,
            "step": range(6),
            "leaf": [1, 1, 2, 2, 2, 1],
            "act_torque": [0.5, -0.5, 2.0, -2.0, -1.0, 1.0],
            "reward": 0.0,
            "obs_cos_theta": np.cos(angle),
            "obs_sin_theta": np.sin(angle),
            "obs_angular_velocity": [0.1, 0.1, 1.0, 1.0, -1.0, -1.0],
        }
    )
    frame.attrs.update(env="Pendulum-v1", action_names=["torque"], discrete=False)
    return frame


def test_pendulum_phases_and_pumping():
    trace = _pendulum_trace()
    assert it.pendulum_phase(trace).tolist() == ["balance", "balance"] + ["swing-up"] * 4
    phases = it.phase_table(trace).set_index(["phase", "leaf"])
    assert phases.loc[("swing-up", 2), "visits"] == 3
    assert phases.loc[("swing-up", 2), "pumping"] == pytest.approx(2 / 3)  # 2*1 > 0, -2*1 < 0, -1*-1 > 0
    assert phases.loc[("balance", 1), "share_of_leaf"] == pytest.approx(2 / 3)
    assert phases.loc[("balance", 1), "mean_torque"] == pytest.approx(0.0)
    assert phases.loc[("swing-up", 1), "pumping"] == 0.0  # torque 1, velocity -1
    assert it.leaf_roles(phases.reset_index()) == {1: "balances", 2: "pumps energy in the swing-up"}
    eps = it.episode_table(trace)
    assert math.isnan(eps["action_switches"].iloc[0]) and eps["leaf_switches"].iloc[0] == 2


def test_run_folder_reading_and_switch_table(tmp_path):
    model = TreeModel(cart_tree())
    run = tmp_path / "runs" / "cart_tree" / "seed0"
    run.mkdir(parents=True)
    write_json(run / "tree.json", {**meta_of(model), "visits": [20, 10, 10, 10, 0]})
    pd.DataFrame({"episode": [0, 1], "seed": SEEDS[:2], "return": [500.0, 500.0], "length": [500, 500]}).to_csv(
        run / "eval.csv", index=False
    )
    record = {"seed": 0, "config": {"nsteps": 100}}
    (run / "run.json").write_text(json.dumps({**record, "digest": record_digest(record)}))
    assert it.eval_seeds(run) == SEEDS[:2]
    frames = it.interpret_run(run, tmp_path / "out", n_episodes=1)
    assert (tmp_path / "out" / "rules.csv").is_file() and frames["episodes"]["length"].tolist() == [100]
    assert frames["rules"]["leaf"].tolist() == [1, 3]  # leaf 4 pruned by the stored visits
    summary = pd.DataFrame({"experiment": ["cart_tree"], "env": [ENV], "label": ["tree/constant"], "seed": [0]})
    table = it.switch_table(summary, tmp_path / "runs", n_episodes=2)
    assert list(table.columns) == it.SWITCH_COLUMNS
    assert table["episodes"].iloc[0] == 2 and table["length"].iloc[0] == 100
    assert table["leaves_used"].iloc[0] in (2, 3) and 0 < table["top_leaf_share"].iloc[0] <= 1


def test_replayed_test_episodes_match_a_trained_runs_files(tmp_path):
    from tree_es.cli import main

    run = tmp_path / "pend" / "seed3"
    assert (
        main(
            [
                "train",
                "--env",
                "Pendulum-v1",
                "--init-depth",
                "1",
                "--max-env-steps",
                "4000",
                "--test-episodes",
                "3",
                "--seed",
                "3",
                "--out",
                str(run),
                "--quiet",
            ]
        )
        == 0
    )
    frames = it.interpret_run(run)
    ev = pd.read_csv(run / "eval.csv")
    assert frames["episodes"]["seed"].tolist() == ev["seed"].tolist()
    np.testing.assert_allclose(frames["episodes"]["return"], ev["return"], rtol=1e-9)
    visits = json.loads((run / "tree.json").read_text())["visits"]
    leaves = frames["leaves"].set_index("leaf")["visits"]
    assert {int(k): int(v) for k, v in leaves.items()} == {i: visits[i] for i in (1, 2) if visits[i]}
    assert set(frames["phases"]["phase"]) <= {"balance", "swing-up"} and "pumping" in frames["phases"]
    assert frames["rules"]["visits"].sum() == sum(ev["length"])


# ---- the chapter's switch table (tree_es.study.switches) ---------------------------------------------
def _switch_row(env, slug, experiment, label, seed, switches, leaf_switches, used, share, regions, length, episodes=10):
    return {
        "env": env,
        "slug": slug,
        "experiment": experiment,
        "label": label,
        "seed": seed,
        "episodes": episodes,
        "test_mean": 0.0,
        "action_switches": switches,
        "leaf_switches": leaf_switches,
        "leaves_visited": used,
        "leaves_used": used,
        "top_leaf_share": share,
        "actions_used": 2.0,
        "regions_visited": regions,
        "length": length,
    }


SWITCH_ROWS = [  # as switch_table writes them: an MLP has no leaves (leaf -1), a linear policy one leaf
    _switch_row(ENV, ENV, "cp_mlp", "mlp", 0, 40.0, 0.0, 0, math.nan, 2.0, 480.0),
    _switch_row(ENV, ENV, "cp_tree", "tree/linear", 0, 10.0, 2.0, 2, 0.8, 3.0, 500.0),
    _switch_row(ENV, ENV, "cp_tree", "tree/linear", 1, 15.0, 4.0, 3, 0.7, 4.0, 500.0),
    _switch_row("Pendulum-v1", "Pendulum-v1", "pd_lin", "linear", 0, math.nan, 0.0, 1, 1.0, 1.0, 200.0),
    _switch_row("Pendulum-v1", "Pendulum-v1", "pd_tree", "tree/linear", 0, math.nan, 4.0, 2, 0.6, 2.0, 200.0),
]


def _body(tex: str) -> list[str]:
    return tex.split(r"\midrule", 1)[1].split(r"\bottomrule", 1)[0].strip().splitlines()


def test_switch_latex_exact_rows_and_caption():
    from tree_es.study import switches

    tex = switches.switches_latex(
        pd.DataFrame(SWITCH_ROWS, columns=it.SWITCH_COLUMNS), {"Pendulum-v1": "Pendulum (v1)"}
    )
    assert _body(tex) == [  # trees first; leaf columns of the baselines and action switches on Box: --
        r"CartPole-v1 & tree/linear & 2 & 12.5 & 3.0 & 2.5 & 3.5 & 75\% & 500 \\",
        r" & mlp & 1 & 40.0 & -- & -- & 2.0 & -- & 480 \\",
        r"\midrule",
        r"Pendulum (v1) & tree/linear & 1 & -- & 4.0 & 2.0 & 2.0 & 60\% & 200 \\",
        r" & linear & 1 & -- & -- & -- & 1.0 & -- & 200 \\",
    ]
    assert r"\label{tab:switches}" in tex and r"\begin{tabular}{llrrrrrrr}" in tex and r"\toprule" in tex
    assert (
        "Environment & Model & Runs & Action switches & Leaf switches & Leaves used & Regions & Busiest leaf & Length"
        in tex
    )
    caption = tex.split(r"\caption{", 1)[1].split("}\n", 1)[0]
    assert "its first 10 test episodes." in caption and "fewer" not in caption and "BipedalWalker" not in caption
    assert "piecewise constant too (the argmax" in caption and "A region is a (leaf, action) pair" in caption


def test_switch_latex_names_fewer_episodes_and_the_long_envs():
    from tree_es.study import switches

    assert [switches.switch_episodes(e) for e in (ENV, "LunarLander-v3", "BipedalWalker-v3", "NoSuchEnv-v0")] == [
        10,
        10,
        2,
        10,
    ]
    walker = _switch_row(
        "BipedalWalker-v3", "BipedalWalker-v3", "w", "tree/constant", 0, math.nan, 9.0, 4, 0.5, 4.0, 1600.0, 2
    )
    rows = [{**SWITCH_ROWS[0], "episodes": 5}, walker]
    tex = switches.switches_latex(pd.DataFrame(rows, columns=it.SWITCH_COLUMNS))
    assert (
        r"its first 10 test episodes (2 on \texttt{BipedalWalker-v3}, whose episodes may last more than 1\,000 steps), "
        "or all of them where a run has fewer." in tex
    )
    assert _body(tex)[-1] == r"BipedalWalker-v3 & tree/constant & 1 & -- & 9.0 & 4.0 & 4.0 & 50\% & 1600 \\"
    empty = switches.switches_latex(pd.DataFrame(columns=it.SWITCH_COLUMNS))
    assert r"\emph{No runs to replay.}" in empty and r"\label{tab:switches}" in empty


def test_write_switches_replays_the_main_runs_only(tmp_path):
    from tree_es.study import switches

    model = TreeModel(cart_tree())
    run = tmp_path / "runs" / "cart_tree" / "seed0"
    run.mkdir(parents=True)
    write_json(run / "tree.json", meta_of(model))
    pd.DataFrame({"episode": [0], "seed": SEEDS[:1], "return": [100.0], "length": [100]}).to_csv(
        run / "eval.csv", index=False
    )
    record = {"seed": 0, "config": {"nsteps": 100}}
    (run / "run.json").write_text(json.dumps({**record, "digest": record_digest(record)}))
    common = {
        "env": ENV,
        "env_kwargs": "{}",
        "seed": 0,
        "test_mean": 100.0,
        "solved": False,
        "env_steps": 1,
        "wall_s": 1.0,
    }
    pd.DataFrame(
        [
            {**common, "experiment": "cart_tree", "label": "tree/constant", "role": "model"},
            {**common, "experiment": "no_such_folder", "label": "tree/constant", "role": "growth"},
        ]
    ).to_csv(tmp_path / "summary.csv", index=False)
    table = switches.write_switches(tmp_path / "summary.csv", tmp_path / "runs", tmp_path / "t" / "switches.tex")
    assert table[["experiment", "slug", "episodes", "length"]].values.tolist() == [["cart_tree", ENV, 1, 100.0]]
    tex = (tmp_path / "t" / "switches.tex").read_text()
    assert _body(tex)[0].startswith("CartPole-v1 & tree/constant & 1 & ")
    assert "or all of them where a run has fewer" in tex


def test_rules_rows_split_a_leaf_by_condition_and_action_so_no_row_outgrows_a_page():
    from tree_es.study.readout import rules_rows

    rules = pd.DataFrame(
        [{"leaf": 3, "conditions": "x > 0 and y <= 0", "rule": "hip1 = x; knee1 = y; hip2 = 1", "share": 0.5}]
    )
    rows = rules_rows({"rules": rules, "phases": pd.DataFrame()})
    assert [r[:3] for r in rows] == [
        ["3", "x $>$ 0 and", "hip1 = x"],
        ["", r"y $\le$ 0", "knee1 = y"],
        ["", "", "hip2 = 1"],
    ]
    assert [r[3] for r in rows] == [r"50.0\%", "", ""]
