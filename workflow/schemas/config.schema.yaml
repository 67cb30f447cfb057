$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  config/config.yaml (and config/thesis.yaml, config/test.yaml): which experiments table to
  run and how the pipeline runs it. What each run does is in the table; see config/README.md.
type: object
additionalProperties: false
properties:
  experiments:
    type: string
    default: config/experiments.tsv
    description: path of the experiments table (TSV), relative to the working directory
  partial:
    enum: [true, false, "true", "false"]
    default: false
    description: >
      aggregate, draw and tabulate only the runs that exist, never train; set it
      (--config partial=true, which the command line passes as the text "true") to draw
      incomplete results, e.g. after a failed run
  shipped:
    type: array
    items:
      type: string
    default: []
    description: >
      experiments tables (TSV) whose runs are reported but never trained by this config: their
      run folders under results/runs/ are read where they exist (as with partial, for these
      tables only), and their environments get sections like the main table's; missing runs
      are named in the chapter. Experiment names must differ from the main table's
  allow_import:
    type: array
    items:
      type: string
      pattern: "^[A-Za-z_][A-Za-z0-9_]*([.][A-Za-z_][A-Za-z0-9_]*)*$"
    default: []
    description: >
      modules that rows of the tables may import through an env id `module:Env-v0` (the module
      registers the env). A table names data, not code: a row naming a module not listed here is
      refused before any job and nothing is imported; list a module only if you trust its code.
      Registered Gymnasium ids need nothing here
  sanity_checks:
    type: array
    items:
      type: string
    default: []
    description: >
      environments (as the chapter names them, e.g. `CartPole-v1`) that only check the pipeline:
      their sections, tables and verdicts stay, but the discussion leaves them out of its
      counts and of its reading of the hypothesis (the default config: CartPole-v1 and Acrobot-v1)
  train:
    type: object
    additionalProperties: false
    default: {}
    properties:
      threads:
        type: integer
        minimum: 1
        default: 1
        description: threads per training job, passed to tree_es.search.train as workers
      mem_mb:
        type: integer
        minimum: 100
        default: 2000
        description: memory per training job (resources.mem_mb)
      progress:
        type: [number, boolean]
        minimum: 0
        default: true
        description: seconds between progress lines in the job's log (true 10 s, false or 0 none); log.csv grows every generation either way
      runtime_factor:
        type: number
        exclusiveMinimum: 0
        default: 2.0
        description: safety factor on the estimated runtime (resources.runtime)
      steps_per_second:
        type: object
        additionalProperties:
          type: number
          exclusiveMinimum: 0
        default: {default: 10000}
        description: >
          measured training env steps per second per worker, by env id ("default" for the
          others); resources.runtime = max_env_steps / (steps/s x threads) x runtime_factor
  figures:
    type: object
    additionalProperties: false
    default: {}
    properties:
      grid_points:
        type: integer
        minimum: 2
        default: 200
        description: env-step grid on which learning curves are interpolated
      dpi:
        type: integer
        minimum: 50
        default: 200
        description: resolution of the PNG copies
  stats:
    type: object
    additionalProperties: false
    default: {}
    properties:
      reps:
        type: integer
        minimum: 10
        default: 2000
        description: bootstrap resamples for confidence intervals
      alpha:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.05
        description: 1 - confidence level of the intervals
      seed:
        type: integer
        minimum: 0
        default: 0
        description: seed of the bootstrap
  paper:
    type: object
    default: {}
    description: options of the thesis rules (workflow/rules/paper.smk)
    additionalProperties: false
    properties:
      rollout_frames:
        type: integer
        minimum: 2
        default: 5
        description: frames of the rollout filmstrip, evenly spaced over the episode
      gif_frames:
        type: integer
        minimum: 2
        default: 60
        description: frames of the rollout GIF at most (thinned further to stay under 3 MB)
      gif_fps:
        type: number
        exclusiveMinimum: 0
        default: 15
        description: GIF playback speed (frames per second)
      readout_episodes:
        type: integer
        minimum: 1
        default: 10
        description: test episodes replayed to measure each leaf's share and role (rules tables)
      animation_frames:
        type: integer
        minimum: 2
        default: 120
        description: frames of the tree-and-rollout GIF at most
