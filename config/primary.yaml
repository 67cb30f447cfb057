# The pre-registered primary family of the thesis chapter: the only comparisons that get a
# verdict. Holm's correction runs over the comparisons listed here and no others (one not yet
# registered counts as p = 1); every other comparison in the chapter is exploratory (effect
# sizes, no verdict).
# Read and checked by tree_es.study.primary.load_family (keys, allowed values, what each holds:
# its docstring and docs/paper.md, "The primary family"). Fix a comparison before its runs
# are scored: choose its seeds from a power analysis on tuning runs
# (tree_es.study.power.permutation_power / count_power), then set registered: true.
#
# Keys of a comparison:
#   name         unique (letters, digits, - and _)
#   registered   true once fixed; false: listed, not tested, no verdict
#   env          the env id both experiments ran on
#   tree         the tree experiment (a row of an experiments table)
#   baseline     the baseline experiment
#   statistic    mean (test mean per run, exact permutation test of the difference of means),
#                solved or walks (runs that solve / walk, exact test on the counts)
#   test         for solved / walks: fisher (default) or barnard
#   alternative  greater, less or two-sided
#   reason       why this sidedness, in one sentence
#   seeds        runs per arm, fixed before the runs were scored
#                (tests/test_seed_protocol.py fails when an arm's table row plans fewer)

alpha: 0.05

comparisons:
  - name: lander
    registered: true
    env: LunarLander-v3
    tree: study_lander_tree_linear
    baseline: study_lander_mlp
    statistic: mean
    alternative: greater
    reason: the hypothesis predicts the tree ahead on a task with discrete actions and contact, so only that direction is its finding
    seeds: 10
  - name: walker
    registered: false
    env: BipedalWalker-v3
  - name: hardcore
    registered: false
    env: BipedalWalkerHardcore-v3
  - name: pendulum
    registered: true
    env: Pendulum-v1
    tree: study_pendulum_tree_perceptron
    baseline: study_pendulum_linear
    statistic: mean
    alternative: two-sided
    reason: the hypothesis predicts no advantage of a discontinuous model on a continuous task, so either direction is a finding
    seeds: 10
