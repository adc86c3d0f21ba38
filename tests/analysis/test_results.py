"""A results directory's layout (analysis.results): ``runs/<id>``, ``figures/``, ``stats/``; a
report refuses runs that are missing, unfinished or of other seeds."""

from __future__ import annotations

from pathlib import Path

import pytest

from analysis.results import (
    check_complete_runs,
    figures_dir,
    has_runs,
    run_ids_in,
    run_path,
    stats_dir,
)
from esn_fmu import RunConfig, run
from esn_fmu.errors import OutputError


def test_the_layout_is_runs_figures_and_stats(tmp_path):
    assert run_path(tmp_path, "fig_step_esn_fb") == tmp_path / "runs" / "fig_step_esn_fb"
    assert (
        figures_dir(tmp_path) == tmp_path / "figures" and stats_dir(tmp_path) == tmp_path / "stats"
    )
    assert run_path("s3://bucket/results", "a") == "s3://bucket/results/runs/a"


def test_a_report_takes_complete_runs_of_one_set_of_seeds_only(tmp_path):
    config = RunConfig(method="fb", steps=20)
    run(config, range(3), run_path(tmp_path, "a"))
    run(config, range(3), run_path(tmp_path, "b"))
    run(config, range(2), run_path(tmp_path, "c"))
    assert run_ids_in(tmp_path) == ["a", "b", "c"] and has_runs(tmp_path, ["a", "b"])
    assert not has_runs(tmp_path, ["a", "missing"])
    manifests = check_complete_runs(tmp_path, ["a", "b"])
    assert [m["seeds"] for m in manifests.values()] == [[0, 1, 2]] * 2
    with pytest.raises(OutputError, match="has no runs \\['missing'\\]"):
        check_complete_runs(tmp_path, ["a", "missing"])
    with pytest.raises(OutputError, match="do not have the same seeds"):
        check_complete_runs(tmp_path, ["a", "c"])


def test_an_empty_or_absent_results_directory_has_no_runs(tmp_path):
    assert run_ids_in(tmp_path) == [] and run_ids_in(Path(tmp_path) / "absent") == []
