"""What the project publishes is real: tracked by git, linked correctly, and quoted from the
files the code wrote."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pytest

from analysis.scenarios import CLAIMS
from analysis.publish import BEGIN, END, PUBLISHED, publish, readme_block
from analysis.scenarios import SCENARIOS

ROOT = Path(__file__).resolve().parents[2]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def tracked_files() -> set[str]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip("not a git checkout")
    return set(out.stdout.splitlines())


def markdown_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


@pytest.mark.parametrize("document", markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_names_a_file_git_tracks(document):
    tracked = tracked_files()
    for target in LINK.findall(document.read_text()):
        if re.match(r"^[a-z]+:", target) or target.startswith("#"):
            continue  # a web address or an anchor
        path = (document.parent / target.split("#")[0]).resolve().relative_to(ROOT).as_posix()
        assert path in tracked, f"{document.name} links {target!r}, which git does not track"


def test_the_readme_claims_block_is_generated_from_the_committed_claims():
    text = (ROOT / "README.md").read_text()
    start, end = text.index(BEGIN), text.index(END) + len(END)
    assert text[start:end] == readme_block(ROOT / "docs" / "results" / "claims.json")


def test_the_committed_reproduction_has_every_claim_and_figure_and_no_logs():
    tracked = tracked_files()
    claims = json.loads((ROOT / "docs" / "results" / "claims.json").read_text())
    assert claims["seeds"] == 1000 and [c["id"] for c in claims["claims"]] == [c.id for c in CLAIMS]
    for scenario in SCENARIOS.values():
        assert f"docs/results/figures/{scenario.figure}.png" in tracked
    assert "docs/results/figures/fig_discussion_mechanism.png" in tracked
    assert not [f for f in tracked if f.startswith("docs/") and f.endswith(".parquet")]


def test_publish_copies_the_report_and_figures_and_rewrites_the_readme_block(tmp_path):
    results = tmp_path / "results"
    (results / "figures").mkdir(parents=True)
    (results / "runs").mkdir()
    (results / "runs" / "big.parquet").write_bytes(b"logs")
    claims = {
        "seeds": 7,
        "bootstrap_replicates": 200,
        "level": 0.95,
        "counts": {"holds": 1, "fails": 1, "inconclusive": 0, "not run": 0},
        "claims": [
            {"id": "1a", "claim": "A holds", "verdict": "holds", "criteria": []},
            {
                "id": "1b",
                "claim": "B fails",
                "verdict": "fails",
                "criteria": [
                    {"statistic": "final MAE", "estimate": 0.5, "low": 0.4, "high": "never"}
                ],
            },
        ],
    }
    (results / "claims.json").write_text(json.dumps(claims))
    (results / "report.md").write_text("# report")
    (results / "figures" / "fig_step.png").write_bytes(b"\x89PNG")
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{BEGIN}\nold numbers\n{END}\nrest\n")
    written = publish(results, tmp_path / "docs" / "results", readme=readme)
    assert {p.name for p in written} == {"claims.json", "report.md", "fig_step.png"}
    assert not list((tmp_path / "docs").rglob("*.parquet"))
    text = readme.read_text()
    assert "old numbers" not in text and text.startswith("intro\n") and text.endswith("rest\n")
    assert "of **2 claims 1 hold, 1 fail and 0 are inconclusive**" in text
    assert (
        "| 1b | B fails | **fails** | final MAE = 0.5 [0.4, never] |" in text
        and "A holds" not in text
    )
    assert "[`docs/results/report.md`](docs/results/report.md)" in text
    assert set(PUBLISHED) >= {"report.md", "claims.json"}


def test_the_performance_table_is_the_committed_benchmark_output():
    """docs/performance.md's numbers come from the file benchmarks/bench.py writes, not from
    hand-copied figures."""
    from analysis.publish import BENCH_BEGIN, BENCH_END, BENCH_TABLE, bench_block

    text = (ROOT / "docs" / "performance.md").read_text()
    start, end = text.index(BENCH_BEGIN), text.index(BENCH_END) + len(BENCH_END)
    assert text[start:end] == bench_block(ROOT / BENCH_TABLE)
    table = (ROOT / BENCH_TABLE).read_text()
    assert "per-seed numpy loop" in table and "esn-fmu run" in table and "reproduce" in table


def test_the_readme_is_short_and_its_method_table_is_the_registry():
    from esn_fmu import METHODS

    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    for method, spec in METHODS.items():
        (row,) = [r for r in rows if r.startswith(f"| `{method.value}` |")]
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert cells[1] == spec.label
        assert cells[2:5] == [
            "yes" if v else "no" for v in (spec.feedforward, spec.feedback, spec.prior_phase)
        ]
        assert cells[6].startswith("yes" if spec.in_paper else "no")
