"""`snakemake --report report.html` on the tiny test config: the report builds and embeds
every figure the pipeline drew (issue 14.3). Training is replaced by synthetic run folders
(the test double of test_workflow.py), so what is tested is the report over the real
aggregate, figure, table, chapter and rollout rules."""

from __future__ import annotations

import base64
import re
import time
from pathlib import Path

import pytest
from test_aggregate import ROOT
from test_workflow import copy_workflow, snakemake

pytestmark = pytest.mark.slow  # about 2.5 minutes on 2 cores: the whole default DAG, then the report

FAKE_TRAIN = '''
"""Test double of workflow/scripts/train.py: a synthetic run folder of the row's env and model."""
import sys
from pathlib import Path

sys.path.insert(0, {tests!r})
from test_aggregate import write_fake_run

cfg = snakemake.params.config
write_fake_run(Path(snakemake.output.run).parent, env=cfg["env"], env_kwargs=cfg["env_kwargs"], model=cfg["model"],
               leaf=cfg["leaf"], seed=int(snakemake.wildcards.seed))
'''


def test_report_embeds_every_figure(tmp_path: Path) -> None:
    work = copy_workflow(tmp_path / "wf")
    (work / "workflow/scripts/train.py").write_text(FAKE_TRAIN.format(tests=str(ROOT / "tests")))
    start = time.perf_counter()
    run = snakemake(work, "--configfile", "config/test.yaml", timeout=900)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    report = snakemake(work, "--report", "report.html", "--configfile", "config/test.yaml", timeout=600)
    assert report.returncode == 0, report.stdout[-3000:] + report.stderr[-3000:]
    print(f"pipeline and report in {time.perf_counter() - start:.1f} s")

    html = (work / "report.html").read_text()
    figures = sorted((work / "paper/figures").glob("*.png"))
    stems = {p.stem for p in figures}
    assert {"curves_CartPole-v1", "scores_Pendulum-v1", "rollout_CartPole-v1", "across"} <= stems
    for png in figures:  # each PNG is inside the page itself, byte for byte (self-contained report)
        assert base64.b64encode(png.read_bytes()).decode() in html, png.name
    for gif in (work / "paper/figures").glob("*.gif"):
        assert base64.b64encode(gif.read_bytes()).decode() in html, gif.name
    # the workflow description and the environments' categories are on the page
    assert "tree-es" in html and re.search(r"CartPole-v1", html) and re.search(r"Pendulum-v1", html)
