# The thesis's experiments: LunarLander-v3 and BipedalWalker-v3 (normal and hardcore),
# 10 seeds, thesis budgets. About 75 CPU hours (config/README.md, "Budgets"): run it on
# a cluster, e.g. snakemake --configfile config/thesis.yaml --executor slurm --jobs 100
experiments: config/experiments_thesis.tsv

# Acrobot-v1 checks the pipeline; the discussion does not count it as evidence (config/config.yaml).
sanity_checks: [Acrobot-v1]

train:
  threads: 1
  mem_mb: 2000
  runtime_factor: 1.5
  steps_per_second:
    default: 10000
    LunarLander-v3: 20000
    BipedalWalker-v3: 5000

figures:
  grid_points: 300
  dpi: 200

stats:
  reps: 5000
  alpha: 0.05
  seed: 0

# the thesis table has walker rows of its own; nothing shipped
shipped: []
