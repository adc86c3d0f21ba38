"""Plants in engineering units (issue 22): what the model description declares is shown to the user."""

from __future__ import annotations

import zipfile

from plant_models.fmus import build_fmu


def _with_declared_input(tmp_path):
    with zipfile.ZipFile(build_fmu("tank", 2)) as z:
        items = {name: z.read(name) for name in z.namelist()}
    md = items["modelDescription.xml"].decode()
    at = md.index("<Real", md.index('name="u"'))
    items["modelDescription.xml"] = (md[:at] + '<Real unit="W" min="0" max="2000" nominal="500"' + md[at + 5:]).encode()
    out = tmp_path / "heater.fmu"
    with zipfile.ZipFile(out, "w") as z:
        for name, data in items.items():
            z.writestr(name, data)
    return out


def test_inspect_shows_each_variables_unit_min_max_and_nominal(run_cli, tmp_path):
    result = run_cli("inspect", str(_with_declared_input(tmp_path)))
    assert result.returncode == 0, result.stderr
    (line,) = [line for line in result.stdout.splitlines() if line.strip().startswith("u ")]
    assert "unit=W min=0 max=2000 nominal=500" in line
    (output,) = [line for line in result.stdout.splitlines() if line.strip().startswith("y ")]
    assert "unit=" not in output and "min=" not in output  # nothing declared, nothing shown
