# Default configuration: `snakemake --cores 2` runs it in about 10 minutes on 2 idle cores.
# Every key is documented in config/README.md and checked against
# workflow/schemas/config.schema.yaml when Snakemake starts.

# The experiments table: one row per experiment (a TrainConfig), each run with `seeds` seeds.
# Pick another with --config experiments=config/sweep.tsv
experiments: config/experiments.tsv

# true: aggregate, draw and tabulate only the runs that exist (never train)
partial: false

# Tables whose runs are reported but never trained by this config: their run folders under
# results/runs/ are read where they exist (the walker study's and the growth comparisons' results
# ship with the project; config/walker.yaml, --config experiments=config/growth_lander.tsv and the
# command in config/growth_walker.tsv train them). Missing runs are named in the chapter.
shipped:
  - config/study.tsv
  - config/walker.tsv
  - config/growth_walker.tsv
  - config/growth_lander.tsv

# Modules that module:Env-v0 ids of the tables may import (a row naming any other is refused
# before any job); registered Gymnasium ids need none. List only modules you trust.
allow_import: []

# Environments that several models solve within a few generations: they check the pipeline,
# so the discussion does not count them as evidence on the hypothesis (their verdicts stay).
sanity_checks: [CartPole-v1, Acrobot-v1]

train:
  threads: 1          # workers per training job (tree_es.search.train(workers=...))
  mem_mb: 2000        # resources.mem_mb of a training job
  progress: true      # a progress line every 10 s in logs/train/... (or seconds; false: none)
  runtime_factor: 2.0 # resources.runtime = budget / (steps/s x threads) x this + 1 min
  # measured training throughput per worker (env steps per second, tree_es lockstep
  # evaluation on one core of the development machine); sets resources.runtime
  steps_per_second:
    default: 10000
    CartPole-v1: 50000
    Pendulum-v1: 50000
    LunarLander-v3: 20000
    BipedalWalker-v3: 5000

figures:
  grid_points: 200    # env-step grid of the learning curves
  dpi: 200            # resolution of the PNG copies

stats:
  reps: 2000          # bootstrap resamples of the confidence intervals
  alpha: 0.05         # 95% intervals
  seed: 0
