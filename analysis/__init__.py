"""Analysis of esn-fmu runs: per-step seed statistics, metrics, the paper's figures and the claims
report.

Everything here reads the Parquet logs written by :func:`esn_fmu.runner.run`,
never live simulator objects.
"""

from .loading import SeedStats, seed_stats

__all__ = ["SeedStats", "seed_stats"]
