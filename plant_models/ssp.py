"""Plants that are systems of FMUs: SSP 1.0 archives (``.ssp``) written from the catalogue's FMUs.

An ``.ssp`` holds ``SystemStructure.ssd`` (the system's connectors, its components with their
connectors, the connections, parameter bindings, a DefaultExperiment) and the components' FMUs
under ``resources/``; a parameter binding's values may sit in an ``.ssv`` file beside them.
:func:`write_ssp` writes one from a :class:`System`; :data:`SYSTEMS` are the ones the project
ships (the zoo's valve feeding a tank, and the chains the tests hold to FMPy's ``simulate_ssp``);
:func:`build_ssp` builds one into the FMU cache.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

from .fmu_build.build import cache_dir, copy_into

__all__ = ["Component", "Connection", "System", "SYSTEMS", "build_ssp", "write_ssp"]

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"


@dataclass(frozen=True)
class Component:
    """One FMU of a system: its name in the system, the FMU (a catalogue model, FMI version and
    FMI 1 interface, or a file), the connectors it shows (its inputs and outputs by their FMU
    names)."""

    name: str
    model: str | None = None
    fmi_version: int = 2
    inputs: tuple[str, ...] = ("u",)
    outputs: tuple[str, ...] = ("y",)
    file: Path | None = None
    interface: str | None = None

    def fmu(self) -> Path:
        if self.file is not None:
            return Path(self.file)
        from .fmus import build_fmu

        return build_fmu(self.model, self.fmi_version, interface=self.interface)


@dataclass(frozen=True)
class Connection:
    """``start`` to ``end``, each ``element.connector`` or a system connector's bare name; an
    optional linear transformation ``end = factor * start + offset`` (SSP's
    ``ssc:LinearTransformation``)."""

    start: str
    end: str
    factor: float | None = None
    offset: float | None = None


@dataclass(frozen=True)
class System:
    """A system of FMUs as SSP describes it."""

    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    inputs: tuple[str, ...] = ()
    """The system's input connectors (what a controller drives)."""
    outputs: tuple[str, ...] = ()
    """The system's output connectors (what a controller reads)."""
    units: dict[str, str] = field(default_factory=dict)
    """A system connector's unit, by its name."""
    parameters: dict[str, float] = field(default_factory=dict)
    """Parameter values by ``component.parameter``, bound in ``resources/parameters.ssv``."""
    start_time: float = 0.0
    stop_time: float = 1.0
    description: str = ""


def _connectors(inputs: tuple[str, ...], outputs: tuple[str, ...], units: dict[str, str]) -> str:
    rows = []
    for kind, names in (("input", inputs), ("output", outputs)):
        for name in names:
            unit = units.get(name)
            real = f"<ssc:Real unit={quoteattr(unit)}/>" if unit else "<ssc:Real/>"
            rows.append(f"<ssd:Connector name={quoteattr(name)} kind={quoteattr(kind)}>{real}"
                        "</ssd:Connector>")  # fmt: skip
    return f"<ssd:Connectors>{''.join(rows)}</ssd:Connectors>" if rows else ""


def _endpoint(side: str, text: str) -> str:
    """A connection's ``start``/``end`` attributes for ``element.connector`` (or a system
    connector's bare name: no element)."""
    element, _, connector = text.rpartition(".")
    named = f"{side}Connector={quoteattr(connector)}"
    return f"{side}Element={quoteattr(element)} {named}" if element else named


def system_structure(system: System) -> str:
    """``SystemStructure.ssd`` of ``system`` (SSP 1.0)."""
    elements = []
    for c in system.components:
        elements.append(
            f'<ssd:Component name={quoteattr(c.name)} type="application/x-fmu-sharedlibrary" '
            f"source={quoteattr(f'resources/{c.name}.fmu')}>"
            f"{_connectors(c.inputs, c.outputs, {})}</ssd:Component>"
        )
    connections = []
    for link in system.connections:
        start, end = _endpoint("start", link.start), _endpoint("end", link.end)
        transformation = ""
        if link.factor is not None or link.offset is not None:
            factor = 1.0 if link.factor is None else link.factor
            offset = 0.0 if link.offset is None else link.offset
            transformation = f'<ssc:LinearTransformation factor="{factor!r}" offset="{offset!r}"/>'
        connections.append(f"<ssd:Connection {start} {end}>{transformation}</ssd:Connection>")
    binding = ""
    if system.parameters:
        binding = (
            '<ssd:ParameterBindings><ssd:ParameterBinding source="resources/parameters.ssv"/>'
            "</ssd:ParameterBindings>"
        )
    description = f" description={quoteattr(system.description)}" if system.description else ""
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<ssd:SystemStructureDescription xmlns:ssd="{SSD_NS}" xmlns:ssc="{SSC_NS}" '
        f'version="1.0" name={quoteattr(system.name)}>'
        f"<ssd:System name={quoteattr(system.name)}{description}>"
        f"{_connectors(system.inputs, system.outputs, system.units)}{binding}"
        f"<ssd:Elements>{''.join(elements)}</ssd:Elements>"
        f"<ssd:Connections>{''.join(connections)}</ssd:Connections>"
        "</ssd:System>"
        f'<ssd:DefaultExperiment startTime="{system.start_time!r}" '
        f'stopTime="{system.stop_time!r}"/>'
        "</ssd:SystemStructureDescription>\n"
    )


def parameter_values(parameters: dict[str, float], name: str = "parameters") -> str:
    """An ``.ssv`` file of real-valued ``parameters``."""
    rows = "".join(
        f'<ssv:Parameter name={quoteattr(k)}><ssv:Real value="{v!r}"/></ssv:Parameter>'
        for k, v in parameters.items()
    )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<ssv:ParameterSet xmlns:ssv="{SSV_NS}" version="1.0" name={quoteattr(name)}>'
        f"<ssv:Parameters>{rows}</ssv:Parameters></ssv:ParameterSet>\n"
    )


def write_ssp(system: System, path: str | os.PathLike[str]) -> Path:
    """Write ``system`` as an ``.ssp`` archive at ``path`` (atomically); its path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", system_structure(system))
            for c in system.components:
                z.write(c.fmu(), f"resources/{c.name}.fmu")
            if system.parameters:
                z.writestr("resources/parameters.ssv", parameter_values(system.parameters))
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path


SYSTEMS: dict[str, System] = {
    "valve_tank": System(
        "valve_tank",
        (
            Component("valve", "valve_flow"),
            Component("tank", "tank_level"),
        ),
        (
            Connection("command", "valve.u"),
            Connection("valve.y", "tank.u", factor=1000.0 / 3600.0),  # m3/h -> L/s
            Connection("tank.y", "level"),
        ),
        inputs=("command",),
        outputs=("level",),
        units={"command": "%", "level": "m"},
        parameters={"tank.area": 0.5},
        stop_time=1500.0,
        description="a valve with a rate-limited positioner and backlash feeding a tank whose "
        "outflow goes as the root of its level (the zoo's valve_flow and tank_level)",
    ),
    "chain2": System(
        "chain2",
        (Component("plant", "nonlinear_plant"), Component("tank", "tank")),
        (
            Connection("u", "plant.u"),
            Connection("plant.y", "tank.u"),
            Connection("tank.y", "y"),
        ),
        inputs=("u",),
        outputs=("y",),
        stop_time=10.0,
    ),
    "chain3": System(
        "chain3",
        (
            Component("first", "nonlinear_plant", fmi_version=1),
            Component("tank", "tank", fmi_version=1, interface="cs"),
            Component("last", "nonlinear_plant"),
        ),
        (
            Connection("u", "first.u"),
            Connection("first.y", "tank.u"),
            Connection("tank.y", "last.u"),
            Connection("last.y", "y"),
            Connection("tank.y", "level"),
        ),
        inputs=("u",),
        outputs=("y", "level"),
        parameters={"tank.area": 2.0},
        stop_time=10.0,
    ),
}
SYSTEMS["chain_me"] = System(
    "chain_me",
    (
        Component("plant", "nonlinear_plant", fmi_version=3),
        Component("tank", "tank", fmi_version=1),
    ),
    (Connection("u", "plant.u"), Connection("plant.y", "tank.u"), Connection("tank.y", "y")),
    inputs=("u",),
    outputs=("y",),
    stop_time=10.0,
)
SYSTEMS["overflow"] = System(
    "overflow",
    (Component("plant", "nonlinear_plant"), Component("tank", "overflow_tank", fmi_version=1)),
    (Connection("u", "plant.u"), Connection("plant.y", "tank.u"), Connection("tank.y", "y")),
    inputs=("u",),
    outputs=("y",),
    stop_time=10.0,
)
SYSTEMS["tanks"] = System(
    "tanks",
    (Component("upper", "tank", fmi_version=2), Component("lower", "tank", fmi_version=3)),
    (Connection("u", "upper.u"), Connection("upper.y", "lower.u"), Connection("lower.y", "y")),
    inputs=("u",),
    outputs=("y",),
    stop_time=10.0,
)
"""The systems the project ships: ``valve_tank`` (the zoo's: a valve feeding a tank, its flow
converted from m3/h to L/s by the connection, the tank's area bound by a parameter file); the
chains of two and three co-simulation components (FMI 1 and 2; a parameter binding) the tests
hold to FMPy's ``simulate_ssp``; ``chain_me``, an FMI 3 component feeding an FMI 1
model-exchange tank (which FMPy's master cannot step); ``overflow``, the same feeding an FMI 1
model-exchange tank whose weir makes state events; and ``tanks``, two tanks in cascade whose
FMUs (FMI 2 and 3) hand their state over, so a run of it continues exactly."""


def build_ssp(name: str, out: str | os.PathLike[str] | None = None) -> Path:
    """Build (or take from the cache) the system ``name`` of :data:`SYSTEMS` as an ``.ssp``; its
    path (in the cache unless ``out`` names a directory)."""
    if name not in SYSTEMS:
        raise KeyError(f"unknown system {name!r}: choose one of {', '.join(SYSTEMS)}")
    system = SYSTEMS[name]
    fmus = [c.fmu() for c in system.components]
    digest = hashlib.sha256(system_structure(system).encode())
    digest.update(parameter_values(system.parameters).encode())
    for fmu in fmus:
        digest.update(fmu.read_bytes())
    cached = cache_dir() / f"ssp-{digest.hexdigest()[:32]}" / f"{name}.ssp"
    if not cached.is_file():
        cached.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=cached.parent) as tmp:
            os.replace(write_ssp(system, Path(tmp) / cached.name), cached)
    return cached if out is None else copy_into(cached, out)
