"""Mutation testing of the core modules (issue 16.4; docs/testing.md).

    pip install -c requirements.lock -e ".[test,dev]"
    python tools/mutate.py                      # every core module, 2 processes, niced
    python tools/mutate.py "tree_es.search*"    # only the mutants whose names match
    python tools/mutate.py --report             # summarize the last run again

mutmut (configured in pyproject.toml, `[tool.mutmut]`) changes one thing at a time in the
core modules (a `>` into `>=`, a constant, a dropped argument, ...) and runs the fast tests
that cover the changed function; a mutant no test notices "survives". The run happens in a
copy of `src/`, `tests/` and `pyproject.toml` under `--workdir`, so the working tree is never
touched and can change while it runs. mutmut keeps its results there, and a second run
re-tests only what changed (`--fresh` starts over). The summary (score per module, every
survivor with its diff) goes to stdout and to `<workdir>/report.md`.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from collections import Counter
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COPIED = ("src", "tests", "pyproject.toml")
#: mutmut statuses that count as caught; "no tests" and "survived" count against the score
CAUGHT = ("killed", "timeout", "segfault", "suspicious", "caught by type check")


def copy_tree(workdir: Path, names: tuple[str, ...] = COPIED) -> None:
    """Refresh the copy of `names` (mutmut's own results are kept); note what was copied."""
    workdir.mkdir(parents=True, exist_ok=True)
    commit = subprocess.run(
        ["git", "describe", "--always", "--dirty"], cwd=ROOT, capture_output=True, text=True, check=False
    ).stdout.strip()
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    with (workdir / "copied.txt").open("a") as f:
        f.write(f"copied {', '.join(names)} {stamp} from {ROOT} at {commit or 'no git'}\n")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis")
    for name in names:
        src, dst = ROOT / name, workdir / name
        if dst.is_dir():
            shutil.rmtree(dst)
        if src.is_dir():
            shutil.copytree(src, dst, ignore=ignore)
        else:
            shutil.copy2(src, dst)


def orphaned_workers(workdir: Path) -> list[int]:
    """Pids of multiprocessing workers left running in `workdir` by a test whose process is
    gone. A mutant can make a spawned evaluation worker loop; mutmut's timeout then kills the
    test's process, not the worker, which was started with its own signal handling (workers
    ignore SIGINT and SIGTERM: tree_es.fitness) and would run until the machine is rebooted.
    Linux only (reads /proc); elsewhere none are found."""
    found = []
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            stat = (proc / "stat").read_text()
            cmdline = (proc / "cmdline").read_bytes()
            cwd = os.readlink(proc / "cwd")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == 1 and b"multiprocessing.spawn" in cmdline and Path(cwd).resolve() == workdir.resolve():
            found.append(int(proc.name))
    return found


def mutmut(workdir: Path, *args: str, check: bool = True, capture: bool = False) -> str:
    """Run `mutmut ARGS` in the copy, niced so experiments on the same cores go first, killing
    orphaned evaluation workers of timed-out mutants every 15 seconds."""
    cmd = [sys.executable, "-m", "mutmut", *args]
    out = subprocess.PIPE if capture else None
    with subprocess.Popen(cmd, cwd=workdir, text=True, stdout=out, preexec_fn=lambda: os.nice(5)) as proc:
        while True:
            try:
                stdout, _ = proc.communicate(timeout=15)
                break
            except subprocess.TimeoutExpired:
                for pid in orphaned_workers(workdir):
                    with contextlib.suppress(OSError):
                        os.kill(pid, signal.SIGKILL)
    if check and proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed with exit code {proc.returncode}")
    return stdout if capture else ""


def results(workdir: Path) -> dict[str, str]:
    """Mutant name -> status, from `mutmut results --all true`."""
    out = mutmut(workdir, "results", "--all", "true", capture=True)
    status = {}
    for line in out.splitlines():
        m = re.match(r"\s*(\S+__mutmut_\d+): (.+)$", line)
        if m:
            status[m.group(1)] = m.group(2).strip()
    return status


def module_of(name: str) -> str:
    """`tree_es.search.x__mutmut_3` -> `tree_es.search`."""
    return name.split(".x", 1)[0].split(".x_", 1)[0] if ".x" in name else name.rsplit(".", 1)[0]


def report(workdir: Path, diffs: bool = False) -> str:
    """Markdown summary: score per module and every mutant not caught (with its diff if `diffs`:
    `mutmut show` takes a second or two a mutant)."""
    status = results(workdir)
    if not status:
        raise SystemExit(f"no mutmut results in {workdir}; run without --report first")
    per = {}
    for name, st in status.items():
        per.setdefault(module_of(name), Counter())[st] += 1
    copied = workdir / "copied.txt"
    lines = [line + "  " for line in copied.read_text().splitlines()] if copied.exists() else []
    lines.append("")
    lines += [
        "| module | mutants | caught | survived | no tests | score |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    total = Counter()
    for mod in sorted(per):
        c = per[mod]
        total.update(c)
        lines.append(_row(mod, c))
    lines.append(_row("**all**", total))
    lines.append("")
    left = sorted(n for n, st in status.items() if st not in CAUGHT)
    lines.append(f"## Not caught ({len(left)})")
    for name in left:
        if not diffs:
            lines.append(f"- `{name}` ({status[name]})")
            continue
        diff = mutmut(workdir, "show", name, capture=True, check=False).strip()
        lines += ["", f"### {name} ({status[name]})", "", "```diff", diff, "```"]
    if not diffs:
        lines += ["", f"(the diff of one: `cd {workdir} && mutmut show NAME`; all of them: --report --diffs)"]
    return "\n".join(lines) + "\n"


def _row(mod: str, c: Counter) -> str:
    n = sum(c.values())
    caught = sum(c[s] for s in CAUGHT)
    score = f"{caught / n:.1%}" if n else "-"
    return f"| {mod} | {n} | {caught} | {c['survived']} | {c['no tests']} | {score} |"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("mutants", nargs="*", help="mutant name globs (default: every mutant)")
    p.add_argument(
        "--workdir",
        type=Path,
        default=Path(tempfile.gettempdir()) / "tree-es-mutate",
        help="where the copy and mutmut's results live (default: %(default)s)",
    )
    p.add_argument("--max-children", type=int, default=2, help="parallel mutants (default: %(default)s)")
    p.add_argument("--fresh", action="store_true", help="forget earlier results and test every mutant again")
    p.add_argument("--report", action="store_true", help="only summarize the last run")
    p.add_argument("--diffs", action="store_true", help="put each surviving mutant's diff in the report")
    p.add_argument(
        "--keep-src",
        action="store_true",
        help="refresh only tests/ and pyproject.toml: re-test the survivors against new tests "
        "without regenerating the mutants (also resumes an interrupted run)",
    )
    args = p.parse_args(argv)
    workdir = args.workdir.resolve()
    if not args.report:
        if args.fresh and (workdir / "mutants").exists():
            shutil.rmtree(workdir / "mutants")
            (workdir / "copied.txt").unlink(missing_ok=True)
        copy_tree(workdir, ("tests", "pyproject.toml") if args.keep_src else COPIED)
        mutmut(workdir, "run", "--max-children", str(args.max_children), *args.mutants, check=False)
    text = report(workdir, args.diffs)
    (workdir / "report.md").write_text(text)
    print(text.split("\n## Not caught")[0])
    left = text.split("## Not caught (")[1].split(")")[0]
    print(f"{left} mutants not caught: {workdir / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
