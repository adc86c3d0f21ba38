"""What the analysis commands share: a file backend for their figures, and how a reproduction's
report is named."""

from __future__ import annotations

from typing import Any

from ..report import verdict_counts


def headless() -> None:
    """The commands that draw figures write files, never windows: matplotlib's file backend (the
    library itself leaves the backend to its caller, so figures show inline in a notebook)."""
    import matplotlib

    matplotlib.use("Agg")


def report_md(result: Any) -> str:
    """Where a reproduction's report is (a local path, or inside the object store's URI)."""
    return f"{str(result.out).rstrip('/')}/report.md"


def claims_line(result: Any) -> str:
    c = verdict_counts(result.verdicts)
    return (
        f"{len(result.verdicts)} claims: {c['holds']} hold, {c['fails']} fail, {c['inconclusive']} "
        "inconclusive" + (f", {c['not run']} not run" if c["not run"] else "")
    )
