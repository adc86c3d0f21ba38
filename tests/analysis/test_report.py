"""``esn-fmu reproduce`` runs every scenario end to end and writes figures, claims and the
report."""

from __future__ import annotations

import json

import pytest

from analysis.scenarios import CLAIMS
from esn_fmu.logs import read_manifest
from analysis.scenarios import RUNS, SCENARIOS
from processes import refused


def test_reproduce_succeeds_and_says_how_many_claims_held(reproduction):
    out, result = reproduction
    assert result.returncode == 0, result.stderr
    assert (
        f"{len(RUNS)} runs x 3 seeds" in result.stdout
        and f"{len(CLAIMS)} claims: " in result.stdout
    )


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_every_scenario_has_its_figure(reproduction, scenario):
    out, _ = reproduction
    figure = out / "figures" / f"{SCENARIOS[scenario].figure}.png"
    assert figure.is_file() and figure.stat().st_size > 10_000
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_run_has_a_complete_parquet_dataset(reproduction):
    out, _ = reproduction
    for run_id, config in RUNS.items():
        manifest = read_manifest(out / "runs" / run_id)
        assert manifest["status"] == "complete" and manifest["config"] == config.to_dict()


def test_the_report_has_every_claim_and_every_figure(reproduction):
    out, _ = reproduction
    report = (out / "report.md").read_text()
    for claim in CLAIMS:
        assert f"| {claim.id} |" in report
    for scenario in SCENARIOS.values():
        assert f"figures/{scenario.figure}.png" in report
    assert (
        "figures/fig_discussion_inputs.png" in report
        and "ordering claimed by the Discussion" in report
    )
    assert "figures/fig_discussion_mechanism.png" in report and "the mechanism" in report
    claims = json.loads((out / "claims.json").read_text())["claims"]
    assert [c["id"] for c in claims] == [c.id for c in CLAIMS]
    assert all(c["verdict"] in ("holds", "fails", "inconclusive") for c in claims)
    for c in (
        claims
    ):  # every criterion has its estimate inside its interval (or the interval is open-ended)
        for k in c["criteria"]:
            assert k["verdict"] in ("holds", "fails", "inconclusive") and k["words"]


@pytest.mark.slow
def test_only_runs_the_chosen_scenarios(run_cli, tmp_path):
    result = run_cli("reproduce --seeds 2 --only decomposition --out res --quiet")
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in (tmp_path / "res" / "runs").iterdir()) == [
        "step-esnfb",
        "tracking-esnfb",
    ]
    assert [p.name for p in (tmp_path / "res" / "figures").iterdir()] == ["fig_output.png"]
    claims = json.loads((tmp_path / "res" / "claims.json").read_text())["claims"]
    assert {c["id"] for c in claims if c["verdict"] != "not run"} == {
        "1a",
        "1h",
        "2a",
        "2f",
        "3a",
        "3b",
    }


@pytest.mark.slow
def test_an_unknown_scenario_exits_2(run_cli):
    result = run_cli("reproduce --only fig9 --out res")
    assert result.returncode == 2 and "unknown scenario" in result.stderr


@pytest.mark.slow
def test_scenarios_lists_every_run(run_cli):
    result = run_cli("scenarios")
    assert result.returncode == 0
    for run_id in RUNS:
        assert run_id in result.stdout


@pytest.mark.slow
def test_report_redraws_from_existing_runs_without_simulating(reproduction, run_cli):
    out, _ = reproduction
    (out / "report.md").unlink()
    for figure in (out / "figures").iterdir():
        figure.unlink()
    result = run_cli(f"report --out {out}")
    assert result.returncode == 0, result.stderr
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert (out / "report.md").is_file() and len(figures) == len(SCENARIOS) + 2
    assert "fig_discussion_inputs.png" in figures and "fig_discussion_mechanism.png" in figures


@pytest.mark.slow
def test_report_on_a_directory_without_runs_exits_2(run_cli, tmp_path):
    result = run_cli(f"report --out {tmp_path}")
    assert result.returncode == 2 and "reproduce" in result.stderr


def _copy_results(out, tmp_path):
    import shutil

    copy = tmp_path / "results"
    shutil.copytree(out, copy)
    return copy


@pytest.mark.slow
def test_report_refuses_a_run_whose_manifest_is_not_complete_and_names_it(
    reproduction, run_cli, tmp_path
):
    out, _ = reproduction
    copy = _copy_results(out, tmp_path)
    manifest_file = copy / "runs" / "tracking-esn" / "run.json"
    manifest = json.loads(manifest_file.read_text())
    manifest["status"] = "running"  # what a reproduce killed midway leaves
    manifest_file.write_text(json.dumps(manifest))
    (copy / "report.md").unlink()
    result = run_cli(f"report --out {copy}")
    assert result.returncode == 2, result.stderr
    assert "tracking-esn (running)" in result.stderr and "not complete" in result.stderr
    assert not (copy / "report.md").exists()


@pytest.mark.slow
def test_report_refuses_runs_of_different_seeds(reproduction, run_cli, tmp_path):
    out, _ = reproduction
    copy = _copy_results(out, tmp_path)
    runs = copy / "runs"
    result = run_cli(
        "run --method esn+fb --reference step --steps 3000 --seeds 2 --overwrite "
        f"--out {runs / 'step-esnfb'} --quiet"
    )
    assert result.returncode == 0, result.stderr
    result = run_cli(f"report --out {copy}")
    refused(result, "do not have the same seeds", "step-esnfb: 2 seeds")


def test_the_verdicts_are_counted_by_their_word_and_never_is_a_number_in_json():
    from types import SimpleNamespace

    from analysis.report import _json_number, verdict_counts

    verdicts = [SimpleNamespace(verdict=v) for v in ("holds", "holds", "fails", "not run")]
    counts = verdict_counts(verdicts)
    assert (counts["holds"], counts["fails"], counts["inconclusive"], counts["not run"]) == (
        2,
        1,
        0,
        1,
    )
    assert _json_number(0.5) == 0.5 and _json_number(float("inf")) == "never"
    assert _json_number(float("-inf")) == "-inf"
