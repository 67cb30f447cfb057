"""`tree-es compare RUN...`: the results table and the curves and scores figures of any run
folders, made with or without Snakemake (thesis ch. 3's figures for runs of one's own).

Each folder is read as the pipeline reads it (tree_es.study.aggregate.read_run); runs are
grouped by model label, or by experiment where several experiments share a label. A run's
experiment is its folder's parent name when the folder is ``seed<N>`` (the pipeline's
``results/runs/{experiment}/seed{N}``), else the folder's own name. Every folder given must
be a complete run folder whose digests check (`tree_es.records.read_run_record`), and given
once: otherwise nothing is reported, and the error names each folder that failed.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .aggregate import aggregate
from .figures import FigureData, FigureOptions, write
from .tables import results_markdown, results_numbers

COMPARE_FIGURES = ("curves", "scores")
"""Figure kinds `compare` draws per environment."""


def experiment_of(folder: Path) -> str:
    """The experiment name of a run folder (see the module docstring)."""
    folder = Path(folder).resolve()
    return folder.parent.name if re.fullmatch(r"seed\d+", folder.name) else folder.name


def expected_runs(folders: Sequence[str | Path]) -> list[dict]:
    """The `aggregate` entries of run folders; the seed is the folder's ``seed<N>``, else 0
    (the run's own run.json seed is what the summary shows)."""
    out = []
    for folder in folders:
        match = re.fullmatch(r"seed(\d+)", Path(folder).name)
        out.append(
            {
                "experiment": experiment_of(Path(folder)),
                "seed": int(match.group(1)) if match else 0,
                "path": str(folder),
            }
        )
    return out


def compare_runs(
    folders: Sequence[str | Path],
    out_dir: str | Path,
    options: FigureOptions | None = None,
    formats: Sequence[str] = ("pdf", "png"),
) -> tuple[str, list[Path]]:
    """The Markdown results table of the runs and the figures written (curves and scores per env)."""
    summary, curves, missing = aggregate(expected_runs(folders))
    if not missing.empty:
        reasons = "; ".join(f"{p}: {r}" for p, r in zip(missing["path"], missing["reason"]))
        raise ValueError(
            f"{len(missing)} of the {len(folders)} folders given are not run folders to report ({reasons})"
        )
    options = options or FigureOptions()
    data = FigureData(summary, missing, curves)
    written = []
    for slug in dict.fromkeys(summary["slug"]):
        for kind in COMPARE_FIGURES:
            paths = [Path(out_dir) / f"{kind}_{slug}.{ext}" for ext in formats]
            write(kind, data, slug, options, paths)
            written += paths
    source = f"{len(summary)} readable runs of the {len(folders)} folders given."
    return results_markdown(results_numbers(summary, missing), missing, source), written


def command(args: Any) -> int:
    """`tree-es compare RUN... --out DIR`: the results table on stdout, the figures into DIR."""
    from .. import safeio
    from ..cli import printable_lines
    from ..config import ConfigError
    from .figures import FigureOptions

    st = safeio.lstat(args.out)
    if st is not None and not safeio.is_folder(args.out):
        raise ConfigError(f"--out {args.out}: is a {safeio.kind(st.st_mode)}, not a folder; choose another --out")
    if safeio.is_run_folder(args.out):
        raise ConfigError(
            f"--out {args.out}: is a run folder, whose files are published together; choose another --out"
        )
    safeio.refuse_inside_run_folder(args.out, "--out", "choose another --out")
    try:
        table, written = compare_runs(args.runs, args.out, FigureOptions(grid_points=args.grid_points, reps=args.reps))
    except ValueError as err:
        raise ConfigError(str(err)) from None
    print(printable_lines(table))
    print(printable_lines("\n".join(f"wrote {p}" for p in written)))
    return 0
