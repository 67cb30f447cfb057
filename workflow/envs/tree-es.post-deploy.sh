#!/usr/bin/env bash
# Run by Snakemake inside the new conda environment (tree-es.yaml), in the working folder (the
# project): install tree-es itself; its dependencies are the environment's pinned packages.
set -euo pipefail
pip install --no-deps .
