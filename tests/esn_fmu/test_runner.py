"""A run's summary (esn_fmu.runner): what it counts of the seeds."""

from __future__ import annotations

import numpy as np


def test_a_loop_that_runs_away_is_not_summarised_as_zero_diverged(tmp_path):
    """A plant whose output grows without bound (finite, 1e85 by the end) is no controlled
    loop: the summary counts it as run away, run.json too."""
    from esn_fmu import PlantBase, RunConfig, read_manifest, run

    class Unstable(PlantBase):
        def reset(self, *, seeds):
            self.y = np.ones((len(seeds), 1))
            return self.y.copy()

        def step(self, u_bar):
            self.y = 1.2 * self.y  # whatever the input
            return self.y.copy()

        def close(self):
            pass

    summary = run(
        RunConfig(method="fb", steps=600), range(2), tmp_path / "r", plant_factory=Unstable
    )
    assert summary.n_diverged == 0 and summary.n_ran_away == 2
    assert "0 diverged, 2 ran away (|e| beyond 1000x the reference)" in summary.line(
        RunConfig(method="fb", steps=600), plant="unstable"
    )
    assert read_manifest(tmp_path / "r")["n_ran_away"] == 2
