# The walker study: snakemake --cores 2 --configfile config/walker.yaml
# BipedalWalker-v3 and its hardcore terrain: 5 models x 5 seeds (normal) and 5 models x 3 seeds
# (hardcore), 40 runs of 2 M training steps on envpool, two jobs at a time with one worker each:
# 1 h 45 min on 2 cores from a fresh clone (2026-12-20; config/README.md, "Budgets"). Its results ship with the project
# (results/runs/walker_*, hardcore_*), so the walker sections of the chapter, their figures and
# the walker rollout are redrawn from them without retraining; the walker growth comparison
# (config/growth_walker.tsv) is reported from its shipped runs.
experiments: config/walker.tsv
shipped: [config/growth_walker.tsv]

train:
  threads: 1          # one worker per job, two jobs at once: more throughput than one 2-worker
                      # job at a time, same results (benchmarks/bench_jobs.py)
  mem_mb: 3000
  progress: 30
  runtime_factor: 2.0
  steps_per_second:
    default: 10000
    BipedalWalker-v3: 7000   # per worker, envpool: resources.runtime 11 min; 1-worker jobs two at a
                             # time took 3.8-9.4 min each (median 4.8) in the
                             # end-to-end run of 2026-12-20

figures:
  grid_points: 200
  dpi: 200

stats:
  reps: 2000
  alpha: 0.05
  seed: 0
