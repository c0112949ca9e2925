"""``make bench --against REV``: both trees measured, ratios printed, the temporary worktree removed.
(No speed is asserted: the figures only have to be there and be positive.)"""
import json
import os
import subprocess
import sys

import pytest

from conftest import ROOT


def _git(*args):
    return subprocess.run(["git"] + list(args), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                          universal_newlines=True)


def _worktrees():
    """Paths of the repository's worktrees (their HEADs may move while the test runs)."""
    out = _git("worktree", "list", "--porcelain").stdout
    return {line.split(" ", 1)[1] for line in out.splitlines() if line.startswith("worktree ")}


@pytest.mark.skipif(_git("rev-parse", "HEAD").returncode != 0, reason="not a git checkout")
def test_bench_against_a_revision_prints_the_ratios_and_removes_its_worktree(tmp_path):
    before = _worktrees()
    out = tmp_path / "bench.json"
    p = subprocess.run([sys.executable, "-m", "fgddf_ros.programs.bench", "--against", "HEAD", "--runs", "1",
                        "--steps", "5", "--mc-runs", "1", "--rounds", "1", "--json", str(out)],
                       cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True,
                       timeout=600, env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    assert p.returncode == 0, p.stdout
    for row in ("Monte Carlo CPU", "hs_cf step median", "hs_cf step / centralized step"):
        assert row in p.stdout
    res = json.loads(out.read_text())
    for who in ("this", "rev"):
        assert res["montecarlo"]["cpu_s"][who] > 0
        assert res["step"]["median_ms"][who]["hs_cf"] > 0
        assert res["step"]["hs_cf_to_centralized"][who] > 0
    assert not [w for w in _worktrees() - before if "fgddf-bench-" in w]   # (others may add their own)


def test_bench_against_an_unknown_revision_names_the_option():
    p = subprocess.run([sys.executable, "-m", "fgddf_ros.programs.bench", "--against", "no-such-revision-xyz"],
                       cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, universal_newlines=True,
                       timeout=120)
    assert p.returncode != 0 and "--against" in p.stdout
