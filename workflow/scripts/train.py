"""Snakemake script of rule train: one run of tree_es.search.train into its run folder.

The body sits under ``if __name__ == "__main__"``: with more than one thread the run spawns
worker processes, and a spawned process imports this script again as ``__mp_main__``, where
Snakemake's ``snakemake`` object does not exist.
"""

import contextlib
import traceback
from pathlib import Path

from tree_es.config import ConfigError, TrainConfig
from tree_es.search import train


def main(snakemake) -> None:
    with open(snakemake.log[0], "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        try:
            where = f"{snakemake.wildcards.experiment}/seed{snakemake.wildcards.seed}"
            config = TrainConfig.from_dict(snakemake.params.config, where=where)
            print(f"train {where}: {config.fingerprint()}", flush=True)
            record = train(
                config,
                Path(snakemake.output.run).parent,
                workers=snakemake.threads,
                checkpoint_path=Path(snakemake.params.checkpoint),
                progress=snakemake.params.progress,
                on_mismatch="move",  # a checkpoint of an edited row (or a planted file) is moved aside
            )
            print(
                f"done: test_mean {record['test_mean']:.2f}, solved {record['solved']}, "
                f"{record['env_steps']} env steps in {record['wall_s']:.1f} s ({record['stop_reason']})",
                flush=True,
            )
        except ConfigError as err:  # one line naming the problem, as from the command line
            print(f"error: {err}", flush=True)
            raise SystemExit(2) from None
        except BaseException:
            traceback.print_exc()  # into the job's log, which --show-failed-logs prints
            raise


if __name__ == "__main__":
    main(snakemake)  # noqa: F821 (defined by Snakemake's preamble)
