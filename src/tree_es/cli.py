"""The `tree-es` command: train, evaluate and show tree policies.

    tree-es train --env LunarLander-v3 --leaf linear --seed 0 --out runs/ll
    tree-es evaluate runs/ll/tree.json --episodes 100
    tree-es show runs/ll/tree.json [--stats] [--dot]
    tree-es status results/          # running and finished runs, from their files

Usage errors (bad options, bad config values, unreadable model files) print one line and
exit with code 2; no traceback. A ``module:Env-v0`` id read from a file (a model file, a
--config file) imports its module only if it is named by --allow-import; an id given with
--env on the command line is allowed by that. Text from data files is printed escaped
(`tree_es.safeio.printable`).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from . import safeio
from .config import BACKENDS, ConfigError, Spec, TrainConfig, specs

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2 (argparse's own convention)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _option_type(s: Spec) -> Any:
    """argparse `type` of a setting: the Spec's own parser, its errors in argparse's words."""

    def parse(text: str) -> Any:
        try:
            return s.normalize(s.parse(text))
        except (ValueError, ConfigError) as err:
            raise argparse.ArgumentTypeError(f"{err}; expected {s.allowed()}") from None

    parse.__name__ = s.kind  # argparse names the type in "invalid <type> value"
    return parse


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows an option's default once: the help text's own, else argparse's if it is not None."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "(default:" in text or action.default is None or action.default is argparse.SUPPRESS:
            return text
        return super()._get_help_string(action) or ""


METAVARS = {"json": "JSON", "sizes": "SIZES", "names": "NAMES", "bool": "BOOL"}


def _add_train_options(p: argparse.ArgumentParser) -> None:
    """One option per TrainConfig field, built from its Spec (type, choices, help, default)."""
    for s in specs().values():
        shown = s.show(s.default) or ("env default" if s.kind == "float" else "none")
        kw: dict[str, Any] = {
            "type": _option_type(s),
            "default": None,
            "help": f"{s.doc} Allowed: {s.allowed()}. (default: {shown})",
        }
        if s.kind == "choice":
            kw.update(choices=s.choices, help=f"{s.doc} (default: {shown})")
        else:
            kw["metavar"] = METAVARS.get(s.kind, s.name.upper())
        p.add_argument("--" + s.name.replace("_", "-"), **kw)


def _add_allow_import(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--allow-import",
        action="append",
        default=[],
        metavar="MODULE",
        help="let a module:Env-v0 id read from a file import MODULE (repeatable); without it such "
        "a file imports nothing",
    )


def _add_train(sub: Any) -> None:
    """The `train` subcommand."""
    t = sub.add_parser(
        "train",
        help="train one run and write its folder",
        description="Train one run: CMA-ES over the model's weights, the tree grown on stagnation. "
        "Writes log.csv, tree.json, eval.csv and run.json into --out.",
        formatter_class=_DefaultsFormatter,
    )
    t.add_argument("--out", type=Path, required=True, help="run folder to write")
    t.add_argument(
        "--config",
        type=Path,
        default=None,
        help="JSON file of config fields; options given on the command line override it",
    )
    t.add_argument(
        "--workers", type=int, default=1, help="processes evaluating the population (results do not depend on it)"
    )
    t.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="checkpoint file (default: <out>.checkpoint.pkl beside the run folder)",
    )
    t.add_argument("--fresh", action="store_true", help="ignore an existing checkpoint and start over")
    t.add_argument(
        "--progress",
        type=float,
        default=10.0,
        metavar="SECONDS",
        help="seconds between progress lines when stderr is not a terminal (a bar when it is)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress line or bar")
    _add_allow_import(t)
    _add_train_options(t)


def _add_evaluate(sub: Any) -> None:
    """The `evaluate` subcommand."""
    e = sub.add_parser(
        "evaluate",
        help="score a trained model on held-out episodes",
        description="Run a tree.json on test episodes (the run's test seeds unless --seed is given).",
    )
    e.add_argument("model", type=Path, help="a tree.json written by tree-es train")
    e.add_argument("--episodes", type=int, default=100, help="number of episodes")
    e.add_argument("--seed", type=int, default=None, help="run seed whose test seeds to use (default: the run's own)")
    e.add_argument("--backend", choices=BACKENDS, default="gymnasium", help="simulator")
    e.add_argument("--csv", type=Path, default=None, help="also write one row per episode here")
    _add_allow_import(e)


def _add_show_and_status(sub: Any) -> None:
    """The `show` and `status` subcommands: a model file, run folders."""
    s = sub.add_parser(
        "show",
        help="print a trained tree as text (or DOT)",
        description="Print the tree: splits as equations over named features, leaves as actions. "
        "Nodes never visited on the test episodes are pruned unless --no-prune.",
    )
    s.add_argument("model", type=Path, help="a tree.json written by tree-es train")
    s.add_argument("--stats", action="store_true", help="add each node's visit count on the test episodes")
    s.add_argument("--dot", action="store_true", help="print Graphviz DOT instead of text")
    s.add_argument("--no-prune", action="store_true", help="show unvisited nodes too")
    s.add_argument("--digits", type=int, default=3, help="significant digits of weights")

    st = sub.add_parser(
        "status",
        help="list running and finished runs with their progress",
        description="Every run folder under the paths (run.json or progress.json): state, env steps "
        "done of the budget, incumbent validation score, test mean, speed, elapsed and estimated "
        "time left. Reads only the files, so it works for SLURM jobs on a shared file system.",
    )
    st.add_argument(
        "paths", type=Path, nargs="*", default=[Path("results")], help="folders to search (default: results)"
    )


def _add_retrain_and_compare(sub: Any) -> None:
    """The `retrain` and `compare` subcommands: finished run folders."""
    r = sub.add_parser(
        "retrain",
        help="retrain a finished run from its run.json and compare the files",
        description="Train the config a run folder recorded into --out and report whether tree.json, "
        "eval.csv and log.csv (wall-clock columns aside) are the same; exit 1 if not.",
    )
    r.add_argument("run", type=Path, help="a finished run folder")
    r.add_argument("--out", type=Path, required=True, help="run folder to write")
    r.add_argument("--quiet", action="store_true", help="no progress line or bar")

    c = sub.add_parser(
        "compare",
        help="results table, learning curves and test scores of run folders",
        description="Print the results table (Markdown) of the run folders and write the learning "
        "curves (IQM with a bootstrap band) and test-score figures per environment, as the "
        "pipeline draws them (tree_es.study.compare).",
    )
    c.add_argument("runs", type=Path, nargs="+", help="run folders written by tree-es train or the pipeline")
    c.add_argument("--out", type=Path, default=Path("compare"), help="folder for the figures (default: compare)")
    c.add_argument("--reps", type=int, default=2000, help="bootstrap resamples of the bands")
    c.add_argument("--grid-points", type=int, default=200, help="env-step grid of the learning curves")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of `tree-es` (all subcommands)."""
    from . import __version__

    parser = _Parser(prog="tree-es", description="Interpretable binary-tree policies trained with CMA-ES.")
    parser.add_argument("--version", action="version", version=f"tree-es {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    for add in (_add_train, _add_evaluate, _add_show_and_status, _add_retrain_and_compare):
        add(sub)
    return parser


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The TrainConfig given by --config and the options (options win)."""
    from .safeio import CONFIG_BYTES, ReadError, load_json

    data: dict[str, Any] = {}
    if args.config is not None:
        try:
            data = load_json(args.config, CONFIG_BYTES, "config file")
        except ReadError as err:
            raise ConfigError(f"--config {err}") from None
        if isinstance(data, dict) and "config" in data and isinstance(data["config"], dict):
            data = data["config"]  # a run.json works too
        if not isinstance(data, dict):
            raise ConfigError(f"--config {args.config}: expected a JSON object")
    for f in dataclasses.fields(TrainConfig):
        value = getattr(args, f.name, None)
        if value is not None:
            data[f.name] = value
    return TrainConfig.from_dict(data, where="config")


def _train(args: argparse.Namespace) -> int:
    from .search import train

    config = config_from_args(args)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if not 1 <= args.workers <= cores:
        raise ConfigError(
            f"--workers: expected an integer from 1 to {cores} (the cores this process may use), got {args.workers}"
        )
    if not args.progress >= 0:
        raise ConfigError(f"--progress: expected seconds >= 0, got {args.progress}")
    record = train(
        config,
        args.out,
        workers=args.workers,
        checkpoint_path=args.checkpoint,
        progress=0.0 if args.quiet else args.progress,
        fresh=args.fresh,
    )
    solved = "solved" if record["solved"] else "not solved"
    print(
        f"{config.env} {config.label} seed {config.seed}: test {record['test_mean']:.1f} "
        f"± {record['test_std']:.1f} over {config.test_episodes} episodes ({solved}, threshold "
        f"{record['solve_threshold']}), {record['n_nodes']} nodes, {record['env_steps']:,} env steps, "
        f"{record['wall_s']:.0f} s -> {args.out}"
    )
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import numpy as np

    from .evaluate import evaluate_model
    from .records import write_csv
    from .safeio import printable

    if args.csv is not None:  # refused before any episode runs
        safeio.check_output_file(args.csv, "--csv", {"model file": args.model})
    result = evaluate_model(args.model, args.episodes, args.seed, args.backend)
    r = result.returns
    print(
        f"{printable(result.env)}: mean {np.mean(r):.2f} ± {np.std(r):.2f}, median {np.median(r):.2f}, "
        f"min {np.min(r):.2f}, max {np.max(r):.2f} over {args.episodes} episodes (test seeds of run seed {result.seed})"
    )
    if args.csv:  # safeio.write_atomic: a regular file, never through a link
        write_csv(args.csv, ["episode", "seed", "return", "length"], result.rows())
    return 0


def _show(args: argparse.Namespace) -> int:
    from .export import export_dot, export_text
    from .modelfile import load_model
    from .safeio import printable
    from .tree import prune_with_visits

    if not 1 <= args.digits <= 17:
        raise ConfigError(f"--digits: expected an integer from 1 to 17, got {args.digits}")
    model, meta = load_model(args.model)
    if not hasattr(model, "tree"):
        sizes = " -> ".join(str(s) for s in model.layout().sizes)
        print(f"mlp {sizes} ({model.n_weights} weights): not a tree, nothing to draw")
        return 0
    tree, visits = model.tree, meta.get("visits")
    if visits is not None and not args.no_prune:
        before = tree.n_nodes
        tree, visits = prune_with_visits(tree, visits)
        header = f"# {printable(meta['env'])}: {before} nodes, {tree.n_nodes} after pruning nodes never visited on the test episodes"
    else:
        header = f"# {printable(meta['env'])}: {tree.n_nodes} nodes"
    names = [printable(n) for n in meta.get("feature_names") or [f"x{i}" for i in range(tree.n_inputs)]]
    actions = [printable(a) for a in meta.get("action_names") or [f"a{i}" for i in range(tree.n_outputs)]]
    discrete = bool(meta.get("discrete", True))
    shown_visits = visits if args.stats else None
    if args.dot:
        print(export_dot(tree, names, actions, discrete, shown_visits, args.digits))
    else:
        print(header)
        print(export_text(tree, names, actions, discrete, shown_visits, args.digits))
    return 0


def _status(args: argparse.Namespace) -> int:
    from .status import collect, format_status

    missing = [str(p) for p in args.paths if not p.is_dir()]
    if missing:
        raise ConfigError(f"no such folder: {', '.join(missing)}")
    rows = collect(args.paths)
    print(printable_lines(format_status(rows)))
    problems = [r.problem for r in rows if r.problem]
    for problem in problems:  # one line per folder that is not shown
        print(f"tree-es status: error: {one_line(problem)}", file=sys.stderr)
    return EXIT_USAGE if problems else 0


#: commands that live on the study side, found by name: the learning side imports none of it
STUDY_COMMANDS = {"compare": "tree_es.study.compare"}


def _study_command(name: str) -> Any:
    """The `command(args)` function of a study-side command."""
    import importlib

    return importlib.import_module(STUDY_COMMANDS[name]).command


def one_line(text: str) -> str:
    """A message as one printable line: control characters (a newline in a user's value)
    escaped as Python would write them."""
    from .safeio import printable

    return printable(text.strip())


def printable_lines(text: str) -> str:
    """Lines of output whose cells come from data files, each escaped (`safeio.printable`)."""
    from .safeio import printable

    return "\n".join(printable(line) for line in text.split("\n"))


def _retrain(args: argparse.Namespace) -> int:
    from .retrain import retrain

    record, differ = retrain(args.run, args.out, progress=False if args.quiet else 10.0)
    cpu, core = record["machine"].get("cpu"), record["blas"].get("core")
    if differ:
        print(f"{args.out}: differs from {args.run} in {', '.join(differ)} (retrained on {cpu}, BLAS {core})")
        return 1
    print(f"{args.out}: the same tree.json, eval.csv and log.csv as {args.run} (retrained on {cpu}, BLAS {core})")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `tree-es` command."""
    from .fitness import EnvError
    from .policy import allowing, env_module
    from .search import Interrupted
    from .tree import TreeFormatError

    parser = build_parser()
    args = parser.parse_args(argv)
    command = {
        "train": _train,
        "retrain": _retrain,
        "evaluate": _evaluate,
        "show": _show,
        "status": _status,
    }
    try:
        # --env typed on the command line allows its own module
        modules = [*getattr(args, "allow_import", []), *filter(None, [env_module(getattr(args, "env", None) or "")])]
        with allowing(modules):
            run = command[args.command] if args.command in command else _study_command(args.command)
            return run(args)
    except (ConfigError, TreeFormatError) as err:
        print(f"tree-es {args.command}: error: {one_line(str(err))}", file=sys.stderr)
        return EXIT_USAGE
    except EnvError as err:
        print(f"tree-es {args.command}: environment error: {one_line(str(err))}", file=sys.stderr)
        return 1
    except Interrupted as err:
        print(f"tree-es {args.command}: {err}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print(f"tree-es {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `tree-es show ... | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as err:  # e.g. a full disk while writing: the checkpoint keeps the work
        where = f" {err.filename}" if getattr(err, "filename", None) else ""
        print(f"tree-es {args.command}: cannot write or read{where}: {err.strerror or err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
