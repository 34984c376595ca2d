"""The paper reproduction: a CI-sized run of the real pipeline, and the full claims (slow)."""

from __future__ import annotations

import json

import pytest

from pibb_tl.reproduction import reproduce, run_experiments, summarise


def _row(rows, experiment, optimizer="PI^BB"):
    return next(r for r in rows if r["experiment"] == experiment and r["optimizer"] == optimizer)


def test_short_reproduction_writes_the_report(tmp_path):
    path = reproduce(2, tmp_path, progress=False)
    text = path.read_text()
    assert "| case1 wTLTL (paper) | PI^BB | 2/2 |" in text
    data = json.loads((tmp_path / "runs.json").read_text())
    assert len(data["runs"]) == 2 * 10  # 10 experiment/optimizer pairs
    for figure in ("case1_learning_curves.png", "case1_trajectories.png", "case2_prefer_b_reliable.png"):
        assert (tmp_path / figure).stat().st_size > 10_000
    rows = {(r["experiment"], r["optimizer"]): r for r in data["rows"]}
    # the reliable default follows the weights
    assert rows[("case2-prefer-a (reliable)", "PI^BB")]["route_A_first"] == 2
    assert rows[("case2-prefer-b (reliable)", "PI^BB")]["route_B_first"] == 2
    for run in data["runs"]:
        assert run["satisfied"] == (run["robustness"] > 0)


@pytest.mark.slow
def test_paper_claims_over_20_seeds():
    rows = summarise(run_experiments(range(20), progress=False))
    assert _row(rows, "case1 wTLTL (paper)")["satisfied"] >= 19
    assert _row(rows, "case2-prefer-a (reliable)")["route_A_first"] >= 19
    assert _row(rows, "case2-prefer-b (reliable)")["route_B_first"] >= 19
    assert _row(rows, "case2-prefer-a (reliable)")["satisfied"] == 20
    assert _row(rows, "case2-prefer-b (reliable)")["satisfied"] == 20
