"""Packaging and conventions (issue 14.1, 14.4, 14.7): one version, the lock's hashes and
coverage, the README's install command in CI, LICENSE and CITATION.cff, py.typed, the
source fingerprint, and a workflow that finds its targets without sys.argv."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import tree_es
from tree_es.provenance import package_fingerprint, setup_summary, source_fingerprint

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _name(requirement: str) -> str:
    """The normalized project name of a requirement string."""
    return re.sub(r"[-_.]+", "-", re.match(r"[A-Za-z0-9._-]+", requirement).group(0)).lower()  # type: ignore[union-attr]


def lock_lines() -> list[re.Match]:
    """Each entry of requirements.lock: groups name, extras (or None), version, the rest."""
    text = re.sub(r"\\\n\s*", " ", (ROOT / "requirements.lock").read_text())
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            m = re.match(r"([A-Za-z0-9._-]+)(?:\[([^\]]*)\])?==(\S+)(.*)", line)
            assert m, f"requirements.lock: not pinned with ==: {line[:80]}"
            out.append(m)
    return out


def lock_entries() -> dict[str, tuple[str, list[str]]]:
    """name -> (pinned version, its sha256 hashes) of requirements.lock."""
    return {_name(m[1]): (m[3], re.findall(r"--hash=sha256:([0-9a-f]{64})", m[4])) for m in lock_lines()}


def test_packages_required_with_extras_are_pinned_with_them() -> None:
    """pip's hash-checking mode takes `markdown-it-py[linkify]` (textual's requirement) for an
    unpinned one, and fails the install, unless the lock pins it with that extra."""
    from packaging.requirements import Requirement

    pinned = {_name(m[1]): set(filter(None, (m[2] or "").split(","))) for m in lock_lines()}
    lacking = []
    for dist in metadata.distributions():
        for spec in dist.requires or []:
            req = Requirement(spec)
            if req.extras and _name(req.name) in pinned and (req.marker is None or "extra" not in str(req.marker)):
                if not req.extras <= pinned[_name(req.name)]:
                    lacking.append(f"{dist.metadata['Name']} needs {spec}")
    assert not lacking, lacking
    assert pinned["markdown-it-py"] == {"linkify"} and pinned["gymnasium"] == {"box2d"}


def test_one_version_everywhere() -> None:
    assert "version" in PYPROJECT["project"]["dynamic"] and "version" not in PYPROJECT["project"]
    assert metadata.version("tree-es") == tree_es.__version__
    cff = (ROOT / "CITATION.cff").read_text()
    assert re.search(rf'^version: "{re.escape(tree_es.__version__)}"$', cff, re.M)
    out = subprocess.run([sys.executable, "-m", "tree_es.cli", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout == f"tree-es {tree_es.__version__}\n"


def test_license_citation_changelog_and_typed_marker() -> None:
    license_text = (ROOT / "LICENSE").read_text()
    assert license_text.startswith("MIT License\n\nCopyright (c) 2026 tree-es authors\n")
    assert PYPROJECT["project"]["license"] == "MIT"
    assert "cff-version: 1.2.0" in (ROOT / "CITATION.cff").read_text()
    assert "## [Unreleased]" in (ROOT / "CHANGELOG.md").read_text()
    assert (Path(tree_es.__file__).parent / "py.typed").exists()


def test_lock_pins_every_requirement_with_hashes() -> None:
    lock = lock_entries()
    assert all(hashes for _, hashes in lock.values()), [n for n, (_, h) in lock.items() if not h]
    project = PYPROJECT["project"]
    wanted = list(project["dependencies"]) + [r for extra in project["optional-dependencies"].values() for r in extra]
    missing = sorted({_name(r) for r in wanted} - set(lock))
    assert not missing, f"requirements.lock lacks {missing}: regenerate it (see its header)"
    for dist in ("numpy", "cma", "gymnasium", "snakemake", "pygments", "ruff"):  # what this venv runs is the lock
        assert metadata.version(dist) == lock[dist][0], dist


def test_python_range_matches_classifiers_and_readme() -> None:
    project = PYPROJECT["project"]
    assert project["requires-python"] == ">=3.11,<3.14"
    versions = sorted(
        c.rsplit(" ", 1)[1] for c in project["classifiers"] if c.startswith("Programming Language :: Python :: 3.")
    )
    assert versions == ["3.11", "3.12", "3.13"]
    assert "Python 3.11, 3.12 or 3.13 on Linux x86_64" in (ROOT / "README.md").read_text()
    assert (3, 11) <= sys.version_info[:2] <= (3, 13)


def test_ci_runs_the_readme_install_and_the_linters() -> None:
    readme = (ROOT / "README.md").read_text()
    install = re.search(r"^python3 -m venv \.venv && .*$", readme, re.M)
    assert install and "--require-hashes -r requirements.lock" in install[0]
    ci = (ROOT / ".ci" / "run").read_text()
    assert install[0] in ci.splitlines()
    for check in ("ruff check .", "ruff format --check .", "snakefmt --check .", "mypy", "snakemake --lint"):
        assert check in ci.splitlines(), check
    assert "python tools/conda_env.py --check" in ci.splitlines()


def test_the_conda_environment_of_the_rules_is_the_lock() -> None:
    """workflow/envs/tree-es.yaml (every rule's `conda:`) pins exactly the lock's packages with
    the lock's hashes, as tools/conda_env.py writes it."""
    import yaml

    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import conda_env
    finally:
        sys.path.pop(0)
    env_file = ROOT / "workflow" / "envs" / "tree-es.yaml"
    assert env_file.read_text() == conda_env.env_text((ROOT / "requirements.lock").read_text()), (
        "workflow/envs/tree-es.yaml is stale: run python tools/conda_env.py"
    )
    pip = yaml.safe_load(env_file.read_text())["dependencies"][-1]["pip"]
    pinned = {_name(line.split("==")[0].split("[")[0]): line for line in pip}
    lock = lock_entries()
    assert set(pinned) == set(lock)
    for name, (version, hashes) in lock.items():
        assert f"=={version}" in pinned[name] and set(re.findall(r"sha256:([0-9a-f]{64})", pinned[name])) == set(hashes)
    rules = [ROOT / "Snakefile", *sorted((ROOT / "workflow" / "rules").glob("*.smk"))]
    assert all('"../envs/tree-es.yaml"' in p.read_text() for p in rules if "script:" in p.read_text())


def test_fingerprint_follows_the_learning_side_source(tmp_path: Path) -> None:
    copy = tmp_path / "tree_es"
    shutil.copytree(Path(tree_es.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert source_fingerprint(copy) == package_fingerprint()
    (copy / "study" / "extra.py").write_text("X = 1\n")  # the study side never runs in training
    assert source_fingerprint(copy) == package_fingerprint()
    with (copy / "search.py").open("a") as f:
        f.write("\n")
    changed = source_fingerprint(copy)
    assert re.fullmatch(r"[0-9a-f]{16}", changed) and changed != package_fingerprint()
    with (copy / "_step.c").open("a") as f:  # the step kernel runs in training too
        f.write("\n")
    assert source_fingerprint(copy) not in (changed, package_fingerprint())


def test_setup_summary_collects_machines_and_versions() -> None:
    a = {"versions": {"numpy": "2.4.6", "python": "3.11.7"}, "machine": {"host": "n1", "cpu": "Xeon", "cores": 2}}
    b = {"versions": {"numpy": "2.4.6", "python": "3.12.1"}, "machine": {"host": "n2", "cpu": "Xeon", "cores": 2}}
    c = {"versions": {"numpy": "2.3.0"}, "machine": {"host": "laptop", "cpu": "M1", "cores": 8}}
    summary = setup_summary([a, b, c, {"versions": {}}])
    assert summary["runs"] == 4 and summary["unknown_machine"] == 1
    assert [(m["cpu"], m["cores"], m["hosts"], m["runs"]) for m in summary["machines"]] == [
        ("Xeon", 2, ["n1", "n2"], 2),
        ("M1", 8, ["laptop"], 1),
    ]
    assert summary["versions"] == {"numpy": ["2.3.0", "2.4.6"], "python": ["3.11.7", "3.12.1"]}


def test_workflow_finds_targets_without_argv_and_has_true_comments() -> None:
    sources = [ROOT / "Snakefile", *sorted((ROOT / "workflow" / "rules").glob("*.smk"))]
    for path in sources:
        assert "sys.argv" not in path.read_text(), path.name
    snakefile = (ROOT / "Snakefile").read_text()
    assert 'os.environ.setdefault("OPENBLAS_NUM_THREADS"' not in snakefile
    assert "OPENBLAS_NUM_THREADS" in snakefile and "`threads`" in snakefile


def test_no_learning_side_module_imports_the_study_side() -> None:
    """tree_es.pipeline, the workflow's plan, stands above both sides (it reads the figure and
    table registries as the Snakefile does); no learning-side module imports it either."""
    import ast

    package = Path(tree_es.__file__).parent
    for path in package.rglob("*.py"):
        if "study" in path.relative_to(package).parts or path == package / "pipeline.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.ImportFrom):
                names = [("." * node.level) + (node.module or "")]
                names += [f"{names[0]}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            for name in names:
                parts = name.split(".")
                assert "study" not in parts and "pipeline" not in parts, f"{path.name} imports {name}"
