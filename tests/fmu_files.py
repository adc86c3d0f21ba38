"""FMU files the tests make from the zoo's: a variable's declarations changed as a tool export
would have them."""

from __future__ import annotations

import zipfile

from plant_models.fmus import build_fmu


def tank_declaring(tmp_path, variable: str, attributes: str, name: str = "declared.fmu"):
    """The tank FMU whose ``variable`` declares ``attributes`` (unit, min, max, nominal) on its
    Real element."""
    with zipfile.ZipFile(build_fmu("tank", 2)) as z:
        items = {n: z.read(n) for n in z.namelist()}
    md = items["modelDescription.xml"].decode()
    at = md.index("<Real", md.index(f'name="{variable}"'))
    items["modelDescription.xml"] = (md[:at] + f"<Real {attributes}" + md[at + 5 :]).encode()
    out = tmp_path / name
    with zipfile.ZipFile(out, "w") as z:
        for n, data in items.items():
            z.writestr(n, data)
    return out
