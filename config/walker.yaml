# The walker study: snakemake --cores 2 --configfile config/walker.yaml
# BipedalWalker-v3 and its hardcore terrain: 5 models x 5 seeds (normal), 5 models x 3 seeds
# (hardcore) and the growth comparison's 3 rules x 3 seeds (normal), 49 runs of 2 M training
# steps on envpool with 2 workers: about 2 h 35 min on 2 cores (3.1 minutes per job, measured). Its results ship with the
# project (results/runs/walker_*, hardcore_*), so the walker sections of the chapter, their
# figures and the walker rollout are redrawn from them without retraining.
experiments: config/walker.tsv

train:
  threads: 2          # envpool steps both cores' worth of envs per job
  mem_mb: 3000
  progress: 30
  runtime_factor: 2.0
  steps_per_second:
    default: 10000
    BipedalWalker-v3: 9000   # per worker, envpool (about 18,000 steps/s for a 2-worker job)

figures:
  grid_points: 200
  dpi: 200

stats:
  reps: 2000
  alpha: 0.05
  seed: 0
