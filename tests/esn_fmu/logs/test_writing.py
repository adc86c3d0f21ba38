"""Writing a run directory (esn_fmu.logs.writing): a new output, an existing run replaced only when
asked, a folder esn-fmu did not write never touched."""

from __future__ import annotations

import pytest

from esn_fmu.errors import OutputError
from esn_fmu.logs.writing import prepare_output


def test_a_new_output_is_taken_and_nothing_is_written_yet(tmp_path):
    location = prepare_output(tmp_path / "new")
    assert str(tmp_path / "new") in location.uri and not (tmp_path / "new").exists()


def test_an_existing_run_needs_overwrite_or_resume(finished):
    with pytest.raises(OutputError, match="overwrite"):
        prepare_output(finished)
    assert prepare_output(finished, resume=True) is not None
    assert (finished / "run.json").is_file()  # resuming deletes nothing


def test_a_folder_esn_fmu_did_not_write_is_never_replaced(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("years of work")
    with pytest.raises(OutputError):
        prepare_output(tmp_path / "mine", overwrite=True)
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "years of work"
