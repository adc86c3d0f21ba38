"""What the command line prints (esn_fmu.cli.output): progress on a terminal or a line per unit
without one, the ETA from the first unit, exit codes when standard output fails."""

from __future__ import annotations

import subprocess
import sys

import pytest

from esn_fmu.logs import read_manifest


@pytest.mark.slow
def test_without_a_terminal_run_logs_a_line_per_finished_chunk_and_quiet_silences_it(run_cli):
    result = run_cli("run --method fb --seeds 5 --chunk-size 2 --steps 40 --out r")
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if "esn_fmu.progress" in line]
    assert [line.split(": ", 1)[1].split(" done")[0] for line in lines] == [
        "chunk 1/3",
        "chunk 2/3",
        "chunk 3/3",
    ]
    assert "200 of 200 seed-steps (100 %)" in lines[-1] and "elapsed, ETA" in lines[-1]
    quiet = run_cli("run --method fb --seeds 5 --chunk-size 2 --steps 40 --out q --quiet")
    assert quiet.returncode == 0 and "esn_fmu.progress" not in quiet.stderr


@pytest.mark.slow
def test_a_full_standard_output_is_exit_1_with_the_run_kept(tmp_path):
    with open("/dev/full", "w") as full:
        result = subprocess.run(
            [
                sys.executable,
                *"-m esn_fmu run --method fb --steps 10 --seeds 1 --out r --quiet".split(),
            ],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
            timeout=300,
        )
    assert (
        result.returncode == 1
        and "Traceback" not in result.stderr
        and "Exception ignored" not in result.stderr
    )
    assert "cannot write to standard output (No space left on device)" in result.stderr
    assert read_manifest(tmp_path / "r")["status"] == "complete"


@pytest.mark.slow
@pytest.mark.parametrize("closed", ["1>&-", "2>&-"])
def test_a_closed_standard_stream_does_not_stop_the_run(tmp_path, closed):
    command = f"'{sys.executable}' -m esn_fmu run --method fb --steps 10 --seeds 1 --out r {closed}"
    result = subprocess.run(
        ["sh", "-c", command], cwd=tmp_path, timeout=300, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    assert read_manifest(tmp_path / "r")["status"] == "complete"


def test_the_eta_is_measured_after_the_first_unit_not_over_the_compile(monkeypatch, esn_logs):
    """The first unit of work carries the kernels' compile (or a resumed run's chunks done
    before): the rate, and the ETA, are measured from its end."""
    import logging

    import esn_fmu.cli.output as cli

    clock = iter([0.0, 60.0, 60.0, 62.0, 62.0])  # start; the compile-heavy chunk; a 2 s chunk
    monkeypatch.setattr(cli.time, "monotonic", lambda: next(clock))
    esn_logs.set_level(logging.INFO, logger="esn_fmu.progress")
    display = cli.ProgressDisplay(400, desc="run", quiet=False, unit="chunk", marks=[100, 200, 400])
    display.terminal = False
    display.update(100)
    display.update(100)
    lines = [r.getMessage() for r in esn_logs.records if r.name == "esn_fmu.progress"]
    assert "ETA unknown yet" in lines[0]
    assert lines[1].endswith("ETA 4 s")  # 200 left at 100 per 2 s, not at 200 per 62 s


@pytest.mark.parametrize(
    "seconds, said",
    [(float("nan"), "unknown yet"), (-3.0, "0 s"), (42.4, "42 s"), (600.0, "10.0 min"),
     (7200.0, "2.0 h")],
)  # fmt: skip
def test_a_duration_is_said_in_the_unit_a_reader_takes_in(seconds, said):
    from esn_fmu.cli.output import duration

    assert duration(seconds) == said


def test_exit_codes_are_zero_one_and_two():
    from esn_fmu.cli.output import EXIT_BAD_INPUT, EXIT_OK

    assert (EXIT_OK, EXIT_BAD_INPUT) == (0, 2)
