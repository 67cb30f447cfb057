# The reported study: `snakemake --cores 2 --configfile config/study.yaml` trains the primary
# family's arms (config/study.tsv) and draws the chapter with them; the other shipped tables
# are read as they are. Keys not set here are config/config.yaml's.
experiments: config/study.tsv
shipped:
  - config/walker.tsv
  - config/growth_walker.tsv
  - config/growth_lander.tsv
